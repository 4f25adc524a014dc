#pragma once
// torchvision's resnet50 (He et al. 2016, "Deep Residual Learning", Table 1, 50-layer column) with the v1.5
// Bottleneck (stride on the 3x3 conv2) and torchvision's parameter names, so its state dicts load unchanged:
// conv1, bn1, layer1..layer4 of [3, 4, 6, 3] Bottlenecks (conv1/bn1/conv2/bn2/conv3/bn3, downsample.0 / .1), fc.
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "runtime/graph.h"

namespace vkp {

// The stages in order; the builder stops after `stop_after`.
enum class ResNet50Stage { Stem, Layer1, Layer2, Layer3, Layer4, Pooled, Logits };
const char* resnet50_stage_name(ResNet50Stage stage);
// "stem", "layer1", ..., "logits"; std::nullopt for any other name.
std::optional<ResNet50Stage> parse_resnet50_stage(const std::string& name);

struct ResNet50Config {
  int64_t num_classes = 1000;
  ResNet50Stage stop_after = ResNet50Stage::Logits;  // Layer3 for PoseLecTr, Pooled for the event-camera pose paper
  std::string prefix;  // prepended to every parameter name ("backbone."), empty for torchvision's own names
  // Inference with every BN folded into the conv before it (and that conv's ReLU fused into its epilogue): each
  // conv gets a bias "<conv>.bias", no BN parameters are declared, and the weights come from
  // fold_resnet50_batch_norm(). Evaluation graphs only (a folded BN has no batch statistics).
  bool fold_batch_norm = false;
  // Every width (the stem's 64, each stage's bottleneck width) divided by this: a reduced backbone for lavapipe
  // (1: the paper's ResNet50, whose ImageNet weights load).
  int width_divisor = 1;
};

// Stage outputs; those after stop_after stay invalid (and their parameters are never declared).
struct ResNet50Outputs {
  Tensor stem;    // conv1 -> bn1 -> ReLU -> 3x3/2 max-pool: [N, 64, H/4, W/4]
  Tensor layer1;  // [N, 256, H/4, W/4]
  Tensor layer2;  // [N, 512, H/8, W/8]
  Tensor layer3;  // [N, 1024, H/16, W/16]
  Tensor layer4;  // [N, 2048, H/32, W/32]
  Tensor pooled;  // global average pool of layer4: [N, 2048]
  Tensor logits;  // fc: [N, num_classes]

  // The valid outputs with their stage names, in stage order.
  std::vector<std::pair<std::string, Tensor>> named() const;
};

// `image` is [N, 3, H, W]. BatchNorm runs in train mode when g.training, in eval mode (running statistics) otherwise.
ResNet50Outputs build_resnet50(Graph& g, Tensor image, const ResNet50Config& c = {});

// Host-side tensors by name: a state dict.
struct HostTensor {
  Shape shape;
  std::vector<float> values;
};
using HostTensors = std::map<std::string, HostTensor>;

// The weights of the fold_batch_norm model from torchvision-named ones: for every BN ("<p>bn1", "<p>downsample.1")
// the conv before it ("<p>conv1", "<p>downsample.0") gets fold_conv_bn's weight and a "<conv>.bias"; the BN's
// tensors (num_batches_tracked included) are dropped and everything else (fc) is copied. `eps` is BatchNorm2d's.
HostTensors fold_resnet50_batch_norm(const HostTensors& weights, float eps = 1e-5f);

}  // namespace vkp
