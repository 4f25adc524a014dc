#include "models/event_pose_transformer.h"

#include "layers/conv2d_module.h"
#include "layers/linear.h"
#include "layers/ops/bilinear_pool.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/shape.h"
#include "layers/position_embedding.h"
#include "runtime/error.h"

namespace vkp {

EventPoseTransformerConfig EventPoseTransformerConfig::demo() {
  EventPoseTransformerConfig c;
  c.backbone.stop_after = ResNet50Stage::Layer3;
  // A quarter-width ResNet50: an epoch of the synthetic sequence takes 11 s instead of about 100, and 50 epochs train
  // to an eighth of the mean pose's errors (README, relocalization table).
  c.backbone.width_divisor = 4;
  c.d_model = 32;
  c.nhead = 4;
  c.dim_feedforward = 64;
  c.layers = 1;
  c.dropout = 0.0f;
  c.image_size = 64;
  c.lr = 1e-3;
  c.batch = 16;
  c.epochs = 50;
  c.plateau_patience = 3;
  return c;
}

EventPoseOutputs build_event_pose_transformer(Graph& g, Tensor image, const EventPoseTransformerConfig& c) {
  if (c.backbone.stop_after != ResNet50Stage::Layer3 && c.backbone.stop_after != ResNet50Stage::Layer4)
    fail("event-pose: backbone must stop after layer3 or layer4 (spatial tokens), not {}",
         resnet50_stage_name(c.backbone.stop_after));
  if (c.d_model % c.nhead != 0) fail("event-pose: d_model {} is not a multiple of nhead {}", c.d_model, c.nhead);
  EventPoseOutputs out;
  ResNet50Outputs r = build_resnet50(g, image, c.backbone);
  out.features = c.backbone.stop_after == ResNet50Stage::Layer4 ? r.layer4 : r.layer3;
  const Shape fs = out.features.shape();
  const int64_t n = fs[0], channels = fs[1], h = fs[2], w = fs[3];

  Tensor x = Conv2d(g, "input_proj", channels, c.d_model, 1)(out.features);  // [N, d, h, w]
  Tensor tokens = permute(reshape(x, {n, c.d_model, h * w}), {0, 2, 1});    // [N, h w, d]
  Tensor pos = sine_position_embedding_2d(g, h, w, c.d_model, {.normalize = true});
  const TransformerLayerConfig layer{.d_model = c.d_model,
                                     .nhead = c.nhead,
                                     .dim_feedforward = c.dim_feedforward,
                                     .dropout = c.dropout};
  for (int i = 0; i < c.layers; ++i)
    tokens = TransformerEncoderLayer(g, "encoder.layers." + std::to_string(i), layer)(tokens, {.pos = pos});
  out.tokens = tokens;

  Tensor map = reshape(permute(tokens, {0, 2, 1}), {n, c.d_model, h, w});
  out.pooled = bilinear_pool(map);
  out.pose = Linear(g, "head", c.d_model * c.d_model, c.pose_outputs())(out.pooled);
  return out;
}

}  // namespace vkp
