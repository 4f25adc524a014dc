#include "models/vgg19.h"

#include <array>

#include "layers/conv2d_module.h"
#include "layers/linear.h"
#include "layers/ops/dropout.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/matmul.h"
#include "layers/ops/pool.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {
namespace {

constexpr std::array<const char*, 4> kStageNames = {"features", "fc6", "fc7", "logits"};
constexpr int64_t kPool = 0;  // a max-pool in the configuration list
// Configuration E: conv widths, kPool for each 2x2 max-pool.
constexpr std::array<int64_t, 21> kConfigE = {64,  64,  kPool, 128, 128,   kPool, 256, 256, 256, 256,  kPool,
                                              512, 512, 512,   512, kPool, 512,   512, 512, 512, kPool};
constexpr int64_t kPooledSize = 7;  // nn.AdaptiveAvgPool2d((7, 7))

// torchvision's VGG init for linear layers: N(0, 0.01) weights, zero bias.
Tensor classifier_linear(Graph& g, const std::string& name, Tensor x, int64_t out_features, Activation act) {
  Tensor weight = g.parameter(name + ".weight", {out_features, x.dim(1)}, Init::normal(0.0, 0.01));
  Tensor bias = g.parameter(name + ".bias", {out_features}, Init::zeros());
  return linear_in_row_blocks(x, weight, bias, act);  // fc6 (392 MiB) exceeds lavapipe's 128 MiB binding
}

}  // namespace

const char* vgg19_stage_name(Vgg19Stage stage) { return kStageNames.at(size_t(stage)); }

std::optional<Vgg19Stage> parse_vgg19_stage(const std::string& name) {
  for (size_t i = 0; i < kStageNames.size(); ++i)
    if (name == kStageNames[i]) return Vgg19Stage(i);
  return std::nullopt;
}

std::vector<std::pair<std::string, Tensor>> Vgg19Outputs::named() const {
  std::vector<std::pair<std::string, Tensor>> out;
  const std::array<Tensor, 4> stages = {features, fc6, fc7, logits};
  for (size_t i = 0; i < stages.size(); ++i)
    if (stages[i].valid()) out.emplace_back(kStageNames[i], stages[i]);
  return out;
}

Vgg19Outputs build_vgg19(Graph& g, Tensor image, const Vgg19Config& c) {
  if (image.rank() != 4 || image.dim(1) != 3 || image.dim(2) < 32 || image.dim(3) < 32)
    fail("vgg19: input '{}' has shape {}, expected [N, 3, H, W] with H, W >= 32 (five 2x2 pools)", image.name(),
         shape_str(image.shape()));
  if (c.width_divisor <= 0 || 64 % c.width_divisor != 0)
    fail("vgg19: width_divisor {} must divide 64", c.width_divisor);
  const std::string& p = c.prefix;
  Vgg19Outputs out;

  // Module indices follow nn.Sequential: a conv and its ReLU take two slots, a pool one.
  Tensor h = image;
  int index = 0;
  for (int64_t width : kConfigE) {
    if (width == kPool) {
      h = max_pool2d(h, 2, 2);
      index += 1;
    } else {
      Conv2d conv(g, p + "features." + std::to_string(index), h.dim(1), width / c.width_divisor, 3,
                  Conv2dOptions::square(1, 1));
      h = conv(h, Activation::ReLU);
      index += 2;
    }
  }
  out.features = h;
  if (c.stop_after == Vgg19Stage::Features) return out;

  h = flatten(adaptive_avg_pool2d(out.features, kPooledSize, kPooledSize));
  out.fc6 = classifier_linear(g, p + "classifier.0", h, c.classifier_width, Activation::ReLU);
  if (c.stop_after == Vgg19Stage::Fc6) return out;
  out.fc7 = classifier_linear(g, p + "classifier.3", dropout(out.fc6, c.dropout), c.classifier_width, Activation::ReLU);
  if (c.stop_after == Vgg19Stage::Fc7) return out;
  out.logits = classifier_linear(g, p + "classifier.6", dropout(out.fc7, c.dropout), c.num_classes, Activation::None);
  return out;
}

}  // namespace vkp
