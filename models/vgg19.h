#pragma once
// torchvision's vgg19 without batch norm (Simonyan & Zisserman 2015, Table 1 configuration E) with its parameter
// names: features.{0, 2, 5, ..., 34} 3x3 convs (pad 1) each followed by ReLU, 2x2 max-pools at features.{4, 9, 18,
// 27, 36}, a 7x7 adaptive average pool, and classifier.{0, 3, 6} (fc6, fc7, fc8) with ReLU and Dropout after fc6/fc7.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "runtime/graph.h"

namespace vkp {

enum class Vgg19Stage { Features, Fc6, Fc7, Logits };
const char* vgg19_stage_name(Vgg19Stage stage);
// "features", "fc6", "fc7", "logits"; std::nullopt for any other name.
std::optional<Vgg19Stage> parse_vgg19_stage(const std::string& name);

struct Vgg19Config {
  int64_t num_classes = 1000;
  Vgg19Stage stop_after = Vgg19Stage::Logits;  // Fc7 for the camera-pose CNN paper's 4096-d feature
  float dropout = 0.5f;
  // Reduced sizes for tests (VGG19's 143.7M parameters do not fit lavapipe's heap with gradients): every conv
  // width is divided by width_divisor, and fc6/fc7 have classifier_width outputs.
  int64_t width_divisor = 1;
  int64_t classifier_width = 4096;
  std::string prefix;  // prepended to every parameter name
};

struct Vgg19Outputs {
  Tensor features;  // after features.36: [N, 512, H/32, W/32]
  Tensor fc6;       // ReLU(classifier.0(flatten(avgpool(features)))): [N, 4096]
  Tensor fc7;       // ReLU(classifier.3(fc6)): [N, 4096], the camera-pose CNN paper's feature
  Tensor logits;    // classifier.6: [N, num_classes]

  std::vector<std::pair<std::string, Tensor>> named() const;
};

// `image` is [N, 3, H, W] with H, W >= 32. Dropout is active only when g.training.
Vgg19Outputs build_vgg19(Graph& g, Tensor image, const Vgg19Config& c = {});

}  // namespace vkp
