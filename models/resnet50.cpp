#include "models/resnet50.h"

#include <array>
#include <set>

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

// conv -> BN (+ the skip connection) (-> ReLU), the unit every ResNet layer is made of; torchvision's convs carry
// no bias (BN follows). BN, the skip sum and the ReLU run as one op; folded, one conv with bias, the sum and the
// ReLU in its epilogue.
Tensor conv_bn(Graph& g, const ResNet50Config& c, const std::string& conv_name, const std::string& bn_name, Tensor x,
               int64_t out_channels, int kernel, int stride, Activation act = Activation::None,
               Tensor residual = Tensor()) {
  Conv2dOptions options = Conv2dOptions::square(stride, kernel / 2);
  if (c.fold_batch_norm) return Conv2d(g, conv_name, x.dim(1), out_channels, kernel, options, true)(x, act, residual);
  Conv2d conv(g, conv_name, x.dim(1), out_channels, kernel, options, false);
  return BatchNorm2d(g, bn_name, out_channels)(conv(x), act, residual);
}

Tensor bottleneck(Graph& g, const ResNet50Config& c, const std::string& name, Tensor x, int64_t width, int stride) {
  const int64_t out_channels = width * kExpansion;
  Tensor identity = x;
  if (stride != 1 || x.dim(1) != out_channels)
    identity = conv_bn(g, c, name + ".downsample.0", name + ".downsample.1", x, out_channels, 1, stride);
  Tensor h = conv_bn(g, c, name + ".conv1", name + ".bn1", x, width, 1, 1, Activation::ReLU);
  h = conv_bn(g, c, name + ".conv2", name + ".bn2", h, width, 3, stride, Activation::ReLU);  // v1.5: stride here
  return conv_bn(g, c, name + ".conv3", name + ".bn3", h, out_channels, 1, 1, Activation::ReLU, identity);
}

Tensor resnet_layer(Graph& g, const ResNet50Config& c, const std::string& name, Tensor x, int64_t width, int blocks,
                    int stride) {
  for (int b = 0; b < blocks; ++b) x = bottleneck(g, c, name + "." + std::to_string(b), x, width, b == 0 ? stride : 1);
  return x;
}

// The conv a BN of torchvision's ResNet normalizes: "<p>bnK" follows "<p>convK", "<p>downsample.1" follows
// "<p>downsample.0"; empty for any other name.
std::string conv_before(const std::string& bn) {
  const std::string downsample = "downsample.1";
  if (bn.ends_with(downsample)) return bn.substr(0, bn.size() - 1) + "0";
  size_t dot = bn.rfind('.');
  size_t leaf = dot == std::string::npos ? 0 : dot + 1;
  if (bn.compare(leaf, 2, "bn") != 0) return "";
  return bn.substr(0, leaf) + "conv" + bn.substr(leaf + 2);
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
  if (c.fold_batch_norm && g.training)
    fail(
        "resnet50: fold_batch_norm is for evaluation graphs (Graph::training is set), a folded BN has no batch "
        "statistics");
  const std::string& p = c.prefix;
  auto done = [&](ResNet50Stage s) { return c.stop_after <= s; };
  ResNet50Outputs out;

  if (c.width_divisor < 1 || 64 % c.width_divisor != 0)
    fail("resnet50: width_divisor {} does not divide the stem's 64 channels", c.width_divisor);
  const int64_t div = c.width_divisor;
  Tensor h = conv_bn(g, c, p + "conv1", p + "bn1", image, 64 / div, 7, 2, Activation::ReLU);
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
    h = resnet_layer(g, c, p + resnet50_stage_name(l.stage), h, l.width / div, l.blocks, l.stride);
    out.*l.output = h;
    if (done(l.stage)) return out;
  }

  out.pooled = global_avg_pool(out.layer4);
  if (done(ResNet50Stage::Pooled)) return out;
  out.logits = Linear(g, p + "fc", 512 / div * kExpansion, c.num_classes)(out.pooled);
  return out;
}

HostTensors fold_resnet50_batch_norm(const HostTensors& weights, float eps) {
  auto get = [&](const std::string& name, const std::string& bn) -> const HostTensor& {
    auto it = weights.find(name);
    if (it == weights.end()) fail("fold_resnet50_batch_norm: '{}' is missing (needed to fold BN '{}')", name, bn);
    return it->second;
  };
  const std::string stat = ".running_mean";
  HostTensors folded;
  std::set<std::string> consumed;
  for (const auto& [name, tensor] : weights) {
    if (!name.ends_with(stat)) continue;
    const std::string bn = name.substr(0, name.size() - stat.size());
    const std::string conv = conv_before(bn);
    if (conv.empty()) fail("fold_resnet50_batch_norm: no convolution precedes BN '{}' in ResNet's naming", bn);
    const HostTensor& weight = get(conv + ".weight", bn);
    auto bias = weights.find(conv + ".bias");
    FoldedConv f = fold_conv_bn(weight.values, bias == weights.end() ? std::vector<float>{} : bias->second.values,
                                get(bn + ".weight", bn).values, get(bn + ".bias", bn).values, tensor.values,
                                get(bn + ".running_var", bn).values, eps);
    int64_t out_channels = weight.shape.empty() ? 0 : weight.shape[0];
    folded[conv + ".weight"] = {weight.shape, std::move(f.weight)};
    folded[conv + ".bias"] = {{out_channels}, std::move(f.bias)};
    for (const char* leaf : {".weight", ".bias", ".running_mean", ".running_var", ".num_batches_tracked"})
      consumed.insert(bn + leaf);
  }
  for (const auto& [name, tensor] : weights)
    if (!folded.count(name) && !consumed.count(name)) folded[name] = tensor;
  return folded;
}

}  // namespace vkp
