#pragma once
// Camera pose estimation using CNN (Wattanacheep & Chitsobhuk, ICCCV 2020, section 2): VGG19 fc7 features (4096) -> Latent Semantic
// Analysis to 1000 dimensions -> a small CNN, one model for the rotation (quaternion, 4 outputs) and a separate one
// for the translation (3 outputs).
//
// The paper does not spell out the CNN's layout beyond "4 convolutional layers and max pooling, drop out, dense
// layers" and the filter counts of section 3; what is chosen here: the LSA vector is a 1-channel 1-D signal (as a
// Keras Conv1D over the 1000 values), conv k3 (same padding) x2 -> max-pool 2 -> conv x2 -> max-pool 2 ->
// dropout -> dense (hidden, same activation) -> dense (outputs). The LSA is in models/lsa.h.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "layers/optimizers.h"
#include "models/lsa.h"
#include "models/vgg19.h"
#include "runtime/graph.h"

namespace vkp {

// One of the two regressors. Filter counts: the camera-pose CNN paper's section 3, the outdoor (Cambridge) choice.
struct PoseCnnConfig {
  std::array<int64_t, 4> filters = {128, 128, 64, 64};
  int kernel_size = 3;
  Activation activation = Activation::Tanh;  // searched over {tanh, linear}; the paper does not say which won
  float dropout = 0.5f;
  int64_t dense_hidden = 64;
  int64_t outputs = 4;
  std::string prefix = "rotation.";
};

// `lsa` is [N, L]; returns [N, outputs]. Parameters "<prefix>conv{1..4}.{weight,bias}" (Conv1d layout [O, C, K]),
// "<prefix>dense.{weight,bias}", "<prefix>out.{weight,bias}". Dropout is active only when g.training.
Tensor build_pose_cnn(Graph& g, Tensor lsa, const PoseCnnConfig& c);

struct CameraPoseCnnConfig {
  Vgg19Config vgg{.stop_after = Vgg19Stage::Fc7};
  int image_size = 224;  // square input of VGG19 (paper: "a 224x224 input image")
  int feature_batch = 4; // images per VGG19 forward
  // Training VGG19 on the training images' poses before fc7 is extracted: a linear 7-output head on fc7 (dropped
  // afterwards), MSE on the regressors' own targets (standardized translation, quaternion), Adam. The paper keeps
  // ImageNet's VGG19 fixed (epochs 0). Without ImageNet weights a random VGG19's fc7 carries little of the pose,
  // so the demo config fine-tunes: a stated departure from the paper.
  struct VggFinetune {
    int epochs = 0;
    double lr = 1e-4;
    int batch = 16;
  } vgg_finetune;
  LsaConfig lsa;
  PoseCnnConfig rotation{.filters = {128, 128, 64, 64}, .outputs = 4, .prefix = "rotation."};
  PoseCnnConfig translation{.filters = {128, 128, 128, 64}, .outputs = 3, .prefix = "translation."};
  OptimizerKind optimizer = OptimizerKind::Adam;  // section 3: adam, batch 32, 500 epochs
  double lr = 1e-3;                               // Keras' Adam default (not stated by the paper)
  int batch = 32;
  int epochs = 500;
  uint64_t seed = 1;

  // Reduced for lavapipe: 64x64 images, VGG widths / 8, a 512-wide classifier fine-tuned for 30 epochs, narrow
  // regressors, 150 epochs.
  static CameraPoseCnnConfig demo();
};

// The config as JSON (stored in model files).
std::string camera_pose_cnn_config_json(const CameraPoseCnnConfig& c);

}  // namespace vkp
