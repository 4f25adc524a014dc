#pragma once
// 6-DOF pose estimation for event cameras using a transformer (sections 3 and 4.2): event image -> ResNet50 -> transformer
// encoder -> bilinear pooling -> one FC layer to the pose.
//
// What the paper leaves open and is chosen here: the encoder runs over the spatial tokens of ResNet50's layer4
// (2048 channels, projected to d_model by a 1x1 conv) with DETR's 2-D sine position embedding; the bilinear pool
// (layers/ops/bilinear_pool.h) takes the outer product of the encoder's output tokens with themselves at every
// location. The paper's pose vector is translation + Euler angles (x, y, z, radians, R = Rz Ry Rx); the
// quaternion head (w, x, y, z) is the alternative.
#include <cstdint>
#include <string>

#include "layers/transformer.h"
#include "models/resnet50.h"
#include "runtime/graph.h"

namespace vkp {

enum class RotationHead { Euler, Quaternion };

struct EventPoseTransformerConfig {
  ResNet50Config backbone{.stop_after = ResNet50Stage::Layer4, .prefix = "backbone."};
  int64_t d_model = 256;
  int64_t nhead = 8;
  int64_t dim_feedforward = 1024;
  int layers = 2;
  float dropout = 0.1f;
  RotationHead rotation = RotationHead::Euler;  // paper: "three rotation components represented in Euler angles"
  int image_size = 224;                         // SP-LSTM's 224x224 event image (data/event_image.h)
  // Training (section 4.2): Adam lr 1e-4, reduced x0.1 on a validation plateau, 100 epochs of batch 32, MSE.
  double lr = 1e-4;
  int batch = 32;
  int epochs = 100;
  int plateau_patience = 10;  // PyTorch's default; the paper gives none
  uint64_t seed = 1;

  int64_t pose_outputs() const { return rotation == RotationHead::Euler ? 6 : 7; }
  // Reduced for lavapipe: 64x64 event images, a quarter-width ResNet50 up to layer3 (4x4 tokens), d_model 32, one
  // layer, lr 1e-3, batch 16, 50 epochs.
  static EventPoseTransformerConfig demo();
};

struct EventPoseOutputs {
  Tensor features;  // backbone output [N, C, h, w]
  Tensor tokens;    // encoder output [N, h w, d_model]
  Tensor pooled;    // bilinear pool [N, d_model^2]
  Tensor pose;      // [N, 6] (t, Euler) or [N, 7] (t, quaternion w x y z)
};

// `image` [N, 3, H, W]. Parameters: backbone.* (torchvision resnet50 names after the prefix), input_proj.*,
// encoder.layers.<i>.*, head.*.
EventPoseOutputs build_event_pose_transformer(Graph& g, Tensor image, const EventPoseTransformerConfig& c);

}  // namespace vkp
