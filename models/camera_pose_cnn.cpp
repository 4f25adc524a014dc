#include "models/camera_pose_cnn.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "layers/linear.h"
#include "layers/ops/conv.h"
#include "layers/ops/dropout.h"
#include "layers/ops/pool.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

Tensor build_pose_cnn(Graph& g, Tensor lsa, const PoseCnnConfig& c) {
  if (lsa.rank() != 2) fail("{}cnn: input must be [N, L], got rank {}", c.prefix, lsa.rank());
  if (c.kernel_size < 1 || c.kernel_size % 2 == 0)
    fail("{}cnn: kernel_size {} must be odd (same padding)", c.prefix, c.kernel_size);
  const int64_t n = lsa.shape()[0];
  int64_t length = lsa.shape()[1];
  if (length < 4) fail("{}cnn: the LSA vector has {} values, at least 4 are needed (two 2x max-pools)", c.prefix, length);
  Tensor x = reshape(lsa, {n, 1, length});
  int64_t channels = 1;
  for (int layer = 0; layer < 4; ++layer) {
    const std::string name = c.prefix + "conv" + std::to_string(layer + 1);
    const int64_t fan_in = channels * c.kernel_size;
    Tensor w = g.parameter(name + ".weight", {c.filters[size_t(layer)], channels, c.kernel_size},
                           Init::fan_in_uniform(fan_in));
    Tensor b = g.parameter(name + ".bias", {c.filters[size_t(layer)]}, Init::fan_in_uniform(fan_in));
    x = conv1d(x, w, b, 1, c.kernel_size / 2);
    if (c.activation != Activation::None) x = activate(x, c.activation);
    channels = c.filters[size_t(layer)];
    if (layer == 1 || layer == 3) {  // 2x max-pool after each pair of convolutions
      x = max_pool2d(reshape(x, {n, channels, 1, length}), Pair2d(1, 2), Pair2d(1, 2));
      length /= 2;
      x = reshape(x, {n, channels, length});
    }
  }
  x = flatten(dropout(x, c.dropout), 1);
  x = Linear(g, c.prefix + "dense", channels * length, c.dense_hidden)(x, c.activation);
  return Linear(g, c.prefix + "out", c.dense_hidden, c.outputs)(x);
}

CameraPoseCnnConfig CameraPoseCnnConfig::demo() {
  CameraPoseCnnConfig c;
  c.vgg.width_divisor = 8;
  c.vgg.classifier_width = 512;
  c.image_size = 64;
  c.feature_batch = 16;
  c.vgg_finetune.epochs = 30;
  c.rotation.filters = {16, 16, 16, 16};
  c.translation.filters = {16, 16, 16, 16};
  c.rotation.dense_hidden = c.translation.dense_hidden = 32;
  c.rotation.dropout = c.translation.dropout = 0.2f;
  c.epochs = 150;
  return c;
}

std::string camera_pose_cnn_config_json(const CameraPoseCnnConfig& c) {
  auto head = [](const PoseCnnConfig& p) {
    return nlohmann::json{{"filters", p.filters},         {"kernel_size", p.kernel_size},
                          {"activation", activation_name(p.activation)}, {"dropout", p.dropout},
                          {"dense_hidden", p.dense_hidden}, {"outputs", p.outputs}};
  };
  return nlohmann::json{{"vgg", {{"width_divisor", c.vgg.width_divisor}, {"classifier_width", c.vgg.classifier_width}}},
                        {"image_size", c.image_size},
                        {"vgg_finetune",
                         {{"epochs", c.vgg_finetune.epochs},
                          {"lr", c.vgg_finetune.lr},
                          {"batch", c.vgg_finetune.batch}}},
                        {"lsa_components", c.lsa.components},
                        {"rotation", head(c.rotation)},
                        {"translation", head(c.translation)},
                        {"optimizer", optimizer_name(c.optimizer)},
                        {"lr", c.lr},
                        {"batch", c.batch},
                        {"epochs", c.epochs},
                        {"seed", c.seed}}
      .dump();
}

}  // namespace vkp
