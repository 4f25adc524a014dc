#pragma once
// RMTrack (section 3.2, figure 2): the current frame's crop and the rendering at the previous pose,
// stacked to [N, 6, S, S], go through three stride-2 convolutions without pooling to [N, C, S/8, S/8]
// (112 -> 14x14x384), become S^2/64 tokens for the ViT encoder (models/vit.h: class token, sinusoidal position
// embedding, pre-norm blocks, final LayerNorm), and one fully connected layer on the class token gives the
// relative pose: a rotation vector (3) and the translation change divided by the previous tz (3), the latter
// multiplied by `translation_output_scale` (models/rmtrack_geometry.h has the label convention).
//
// The stem, as the paper leaves kernel sizes open: conv k x k/2 + BatchNorm + ReLU twice, then conv k x k/2 with bias
// and no activation, the token embedding (the paper notes ViT's patch mapping is such a convolution without an
// activation); with correlation_displacement, a cost-volume stem instead (see there). Parameter names:
// stem.conv{1,2,3}.weight, stem.conv3.bias, stem.bn{1,2}.{weight, bias, running_mean, running_var}, vit.*
// (models/vit.h), head.{weight, bias} (on the class token, or on the flattened patch tokens with
// pose_from_patches), and flow_head.{weight, bias} with the auxiliary flow branch.
#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "layers/conv2d_module.h"
#include "layers/linear.h"
#include "layers/ops/batch_norm.h"
#include "models/vit.h"
#include "runtime/graph.h"

namespace vkp {

struct RmtrackConfig {
  int64_t input_size = 112;                          // S: the crop side; a multiple of 8
  int64_t in_channels = 6;                           // frame crop RGB + rendering RGB
  std::array<int64_t, 2> stem_channels = {96, 192};  // conv1, conv2; conv3 gives vit.width
  // Kernel sides of conv1-3 (odd; padding k / 2, stride 2). The paper leaves them open: 3 x 3 throughout by
  // default; larger first kernels (FlowNetS's 7 and 5) see farther across the two stacked images.
  std::array<int64_t, 3> stem_kernels = {3, 3, 3};
  VitConfig vit;                                     // depth 14, width 384, MLP 1152, 6 heads (section 3.2)
  // The head predicts label_t * this for the translation part, so both halves of the label have similar spread
  // under the training perturbation.
  double translation_output_scale = 10.0;
  // DeepIM's auxiliary flow branch (off in the paper's config): a linear map from each patch token to the mean
  // optical flow (x, y, in crop pixels / flow_scale) of the rendering's object pixels under that patch, trained
  // against the flow the renderer's object coordinates give (trainers/rmtrack/pipeline.h); the tracker's flow
  // solvers fit poses to it (models/rmtrack_flow_pose.h).
  bool flow_head = false;
  // Where the pose head reads: false, the class token (the paper's); true, all patch tokens flattened
  // ([N, S^2/64 * C] -> 6), so each patch's weights can carry its place in the crop, as rotation from a motion
  // field needs (a sum over patches of position x displacement).
  bool pose_from_patches = false;
  // 0: the paper's stem on the stacked 6 channels. d > 0: a cost volume (FlowNetC, PWC-Net) between the two
  // images instead. conv1 and conv2 run on the frame crop and the rendering separately (shared weights, 3 input
  // channels) to features at S/4; layers/ops/correlation compares each rendering feature with the frame's within
  // +-d cells (+-4d crop pixels), and conv3 embeds the (2d+1)^2 matching scores next to the rendering's features
  // as the tokens. Displacement, what the flow and the pose are made of, is then measured, not left to be learned.
  int64_t correlation_displacement = 0;

  static RmtrackConfig paper() { return {}; }
  // The demo's shape (scripts/demo.sh): 64x64 crops (8x8 tokens), 2 blocks of width 128, MLP 384, 4 heads.
  static RmtrackConfig demo();
  int64_t tokens() const { return (input_size / 8) * (input_size / 8); }
  bool cost_volume() const { return correlation_displacement > 0; }
  int64_t correlation_channels() const { return (2 * correlation_displacement + 1) * (2 * correlation_displacement + 1); }
};

// The fields of the config as JSON (checkpoints store it; the tracker rebuilds the model from it).
std::string rmtrack_config_json(const RmtrackConfig& config);
RmtrackConfig rmtrack_config_from_json(const std::string& json);

class Rmtrack {
 public:
  Rmtrack(Graph& g, const RmtrackConfig& config = {});
  // x [N, 6, S, S] -> [N, 6]: rotation vector, translation label * translation_output_scale.
  Tensor operator()(Tensor x) const;
  // The relative pose and, with config.flow_head, the flow of each patch: [N, 2, S/8, S/8] (else invalid).
  struct Outputs {
    Tensor pose, flow;
  };
  Outputs forward(Tensor x) const;
  // [N, C, S/8, S/8] -> tokens [N, S^2/64, C].
  Tensor stem(Tensor x) const;

  RmtrackConfig config;
  Conv2d conv1, conv2, conv3;
  BatchNorm2d bn1, bn2;
  VisionTransformer vit;
  Linear head;
  std::optional<Linear> flow;  // flow_head.{weight, bias} with config.flow_head
};

}  // namespace vkp
