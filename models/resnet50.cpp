#include "models/resnet50.h"

#include <array>

#include "layers/conv2d_module.h"
#include "layers/linear.h"
#include "layers/ops/batch_norm.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/pool.h"
#include "runtime/error.h"

namespace vkp {
namespace {

constexpr std::array<const char*, 7> kStageNames = {"stem", "layer1", "layer2", "layer3", "layer4", "pooled", "logits"};
constexpr int64_t kExpansion = 4;  // Bottleneck: the block's output has 4x its width

// conv -> BN, the unit every ResNet layer is made of; torchvision's convs carry no bias (BN follows).
Tensor conv_bn(Graph& g, const std::string& conv_name, const std::string& bn_name, Tensor x, int64_t out_channels,
               int kernel, int stride) {
  Conv2d conv(g, conv_name, x.dim(1), out_channels, kernel, Conv2dOptions::square(stride, kernel / 2), false);
  return BatchNorm2d(g, bn_name, out_channels)(conv(x));
}

Tensor bottleneck(Graph& g, const std::string& name, Tensor x, int64_t width, int stride) {
  const int64_t out_channels = width * kExpansion;
  Tensor identity = x;
  if (stride != 1 || x.dim(1) != out_channels)
    identity = conv_bn(g, name + ".downsample.0", name + ".downsample.1", x, out_channels, 1, stride);
  Tensor h = relu(conv_bn(g, name + ".conv1", name + ".bn1", x, width, 1, 1));
  h = relu(conv_bn(g, name + ".conv2", name + ".bn2", h, width, 3, stride));  // v1.5: the stride is here
  h = conv_bn(g, name + ".conv3", name + ".bn3", h, out_channels, 1, 1);
  return relu(add(h, identity));
}

Tensor resnet_layer(Graph& g, const std::string& name, Tensor x, int64_t width, int blocks, int stride) {
  for (int b = 0; b < blocks; ++b) x = bottleneck(g, name + "." + std::to_string(b), x, width, b == 0 ? stride : 1);
  return x;
}

}  // namespace

const char* resnet50_stage_name(ResNet50Stage stage) { return kStageNames.at(size_t(stage)); }

std::optional<ResNet50Stage> parse_resnet50_stage(const std::string& name) {
  for (size_t i = 0; i < kStageNames.size(); ++i)
    if (name == kStageNames[i]) return ResNet50Stage(i);
  return std::nullopt;
}

std::vector<std::pair<std::string, Tensor>> ResNet50Outputs::named() const {
  std::vector<std::pair<std::string, Tensor>> out;
  const std::array<Tensor, 7> stages = {stem, layer1, layer2, layer3, layer4, pooled, logits};
  for (size_t i = 0; i < stages.size(); ++i)
    if (stages[i].valid()) out.emplace_back(kStageNames[i], stages[i]);
  return out;
}

ResNet50Outputs build_resnet50(Graph& g, Tensor image, const ResNet50Config& c) {
  if (image.rank() != 4 || image.dim(1) != 3)
    fail("resnet50: input '{}' has shape {}, expected [N, 3, H, W]", image.name(), shape_str(image.shape()));
  const std::string& p = c.prefix;
  auto done = [&](ResNet50Stage s) { return c.stop_after <= s; };
  ResNet50Outputs out;

  Tensor h = relu(conv_bn(g, p + "conv1", p + "bn1", image, 64, 7, 2));
  out.stem = max_pool2d(h, 3, 2, 1);
  if (done(ResNet50Stage::Stem)) return out;

  // (stage, width, blocks, stride): Table 1's conv2_x .. conv5_x.
  struct LayerSpec {
    ResNet50Stage stage;
    int64_t width;
    int blocks, stride;
    Tensor ResNet50Outputs::*output;
  };
  const std::array<LayerSpec, 4> layers = {{{ResNet50Stage::Layer1, 64, 3, 1, &ResNet50Outputs::layer1},
                                            {ResNet50Stage::Layer2, 128, 4, 2, &ResNet50Outputs::layer2},
                                            {ResNet50Stage::Layer3, 256, 6, 2, &ResNet50Outputs::layer3},
                                            {ResNet50Stage::Layer4, 512, 3, 2, &ResNet50Outputs::layer4}}};
  h = out.stem;
  for (const LayerSpec& l : layers) {
    h = resnet_layer(g, p + resnet50_stage_name(l.stage), h, l.width, l.blocks, l.stride);
    out.*l.output = h;
    if (done(l.stage)) return out;
  }

  out.pooled = global_avg_pool(out.layer4);
  if (done(ResNet50Stage::Pooled)) return out;
  out.logits = Linear(g, p + "fc", 512 * kExpansion, c.num_classes)(out.pooled);
  return out;
}

}  // namespace vkp
