#include "models/stpose.h"

#include <functional>
#include <optional>

#include "layers/conv2d_module.h"
#include "layers/deformable_transformer.h"
#include "layers/group_norm.h"
#include "layers/linear.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "layers/pose_geometry.h"
#include "layers/position_embedding.h"
#include "layers/token_sparsification.h"
#include "layers/transformer.h"
#include "models/resnet50.h"
#include "runtime/error.h"

namespace vkp {

const char* stpose_translation_name(STPoseTranslation t) {
  return t == STPoseTranslation::BoxCode ? "box" : "metres";
}

STPoseConfig STPoseConfig::demo() {
  STPoseConfig c;
  c.image_height = c.image_width = 96;
  c.hidden = 64;
  c.ffn = 128;
  c.heads = 4;
  c.encoder_layers = 3;
  c.decoder_layers = 2;
  c.group_norm_groups = 16;
  c.dropout = 0.0f;
  c.queries = 4;
  c.batch = 4;
  c.epochs = 8;
  // At 64-96 px the objects are a few pixels wide: the head learns metres far slower than the box code (on D12 at
  // 64 px, 1400 steps: 2.1% vs 11.3% ADD(-S), README).
  c.translation = STPoseTranslation::BoxCode;
  return c;
}

STPoseConfig STPoseConfig::tiny() {
  STPoseConfig c = demo();
  c.image_height = c.image_width = 32;
  c.hidden = 32;
  c.ffn = 48;
  c.heads = 2;
  c.points = 2;
  c.decoder_layers = 1;
  c.group_norm_groups = 8;
  c.queries = 3;
  c.classes = 3;
  c.batch = 1;
  return c;
}

namespace {

DeformableLayerConfig layer_config(const STPoseConfig& c) {
  return {.d_model = c.hidden, .d_ffn = c.ffn, .n_heads = c.heads, .n_levels = c.levels, .n_points = c.points,
          .dropout = c.dropout};
}

// Deformable DETR's encoder reference points: the centre of each token's pixel, normalized, on every level (all
// positions are valid: no padding).
Tensor encoder_reference_points(Graph& g, int64_t batch, const std::vector<SpatialShape>& shapes) {
  const int64_t s = total_spatial_size(shapes), l = int64_t(shapes.size());
  std::vector<float> ref;
  ref.reserve(size_t(s * l * 2));
  for (const SpatialShape& level : shapes)
    for (int64_t y = 0; y < level.h; ++y)
      for (int64_t x = 0; x < level.w; ++x)
        for (int64_t k = 0; k < l; ++k) {
          ref.push_back(float((double(x) + 0.5) / double(level.w)));
          ref.push_back(float((double(y) + 0.5) / double(level.h)));
        }
  return expand(g.constant("encoder_reference_points", {1, s, l, 2}, std::move(ref)), {batch, s, l, 2});
}

// MLP(hidden, hidden, out): Linear - ReLU - Linear, as PoET's heads.
Tensor head_mlp(Graph& g, const std::string& name, Tensor x, int64_t hidden, int64_t out) {
  Tensor h = Linear(g, name + ".layers.0", hidden, hidden)(x, Activation::ReLU);
  return Linear(g, name + ".layers.1", hidden, out)(h);
}

// Class-specific heads predict `width` numbers per class; the query's class picks its row.
Tensor pick_class(Tensor per_class, Tensor onehot, int64_t classes, int64_t width) {
  const int64_t b = per_class.dim(0), q = per_class.dim(1);
  Tensor rows = reshape(per_class, {b, q, classes, width});
  return sum(mul(rows, reshape(onehot, {b, q, classes, 1})), {2});
}

}  // namespace

Tensor build_stpose_encoder(Graph& g, Tensor src, Tensor pos, const std::vector<SpatialShape>& shapes,
                            const STPoseConfig& c, int64_t* kept) {
  const int64_t batch = src.dim(0);
  Tensor ref = encoder_reference_points(g, batch, shapes);
  std::vector<DeformableEncoderLayer> layers;
  for (int l = 0; l < c.encoder_layers; ++l)
    layers.emplace_back(g, "transformer.encoder.layers." + std::to_string(l), layer_config(c));
  // Sec. 3.5.1: one scoring network rates the tokens entering each encoder layer.
  std::optional<TokenSparsification> tas;
  if (c.tas)
    tas.emplace(g, "transformer.encoder.score", TokenSparsificationConfig{.d_model = c.hidden, .keep_ratio = c.keep_ratio});
  if (kept) *kept = tas ? tas->kept(src.dim(1)) : src.dim(1);
  std::vector<std::function<Tensor(Tensor)>> run;
  for (const DeformableEncoderLayer& layer : layers) {
    if (!tas) {
      run.push_back([&layer, pos, ref, &shapes](Tensor x) { return layer(x, pos, ref, x, shapes); });
    } else {
      run.push_back([&layer, &tas, pos, ref, &shapes](Tensor x) {
        return (*tas)(x, {pos, ref}, [&](const SelectedTokens& t) {
          return layer(t.tokens, t.side[0], t.side[1], t.full, shapes);
        });
      });
    }
  }
  // Sec. 3.5.2: encoder l >= 3 reads the sum of a_{l-3} and a_{l-1}.
  std::vector<EncoderCrossLayer> fusions;
  std::vector<const EncoderCrossLayer*> fuse;
  if (c.ecn)
    for (int l = 3; l <= c.encoder_layers; ++l)
      fusions.emplace_back(g, "transformer.encoder.cross_layer." + std::to_string(l), c.hidden);
  for (const EncoderCrossLayer& f : fusions) fuse.push_back(&f);
  return encoder_stack_with_ecn(src, run, fuse).back();
}

STPoseOutputs build_stpose(Graph& g, const STPoseInputs& in, const STPoseConfig& c) {
  const Tensor& image = in.image;
  if (!image.valid() || image.rank() != 4 || image.dim(1) != 3 || image.dim(2) != c.image_height ||
      image.dim(3) != c.image_width)
    fail("stpose: image is {}, expected [B, 3, {}, {}]", image.valid() ? shape_str(image.shape()) : "invalid",
         c.image_height, c.image_width);
  const int64_t b = image.dim(0), q = c.queries, h = c.hidden;
  auto check = [&](const Tensor& t, const char* name, Shape want) {
    if (!t.valid() || t.shape() != want)
      fail("stpose: {} is {}, expected {}", name, t.valid() ? shape_str(t.shape()) : "invalid", shape_str(want));
  };
  check(in.boxes, "boxes", {b, q, 4});
  check(in.box_embedding, "box_embedding", {b, q, 2 * h});
  check(in.query_mask, "query_mask", {b, q});
  if (c.class_specific) check(in.class_onehot, "class_onehot", {b, q, c.classes});
  if (c.levels != 4) fail("stpose: the backbone gives 4 levels (strides 8 to 64), the config asks {}", c.levels);
  if (h % c.heads != 0 || h % c.group_norm_groups != 0)
    fail("stpose: hidden {} must be a multiple of heads {} and GroupNorm groups {}", h, c.heads, c.group_norm_groups);

  // Backbone and input projections (Deformable DETR's input_proj).
  ResNet50Outputs r = build_resnet50(
      g, image,
      {.stop_after = ResNet50Stage::Layer4, .prefix = "backbone.", .width_divisor = c.backbone_width_divisor});
  std::vector<Tensor> maps;
  const std::vector<Tensor> features = {r.layer2, r.layer3, r.layer4};
  for (size_t l = 0; l < features.size(); ++l) {
    const std::string name = "input_proj." + std::to_string(l);
    Tensor x = Conv2d(g, name + ".0", features[l].dim(1), h, 1)(features[l]);
    maps.push_back(GroupNorm(g, name + ".1", c.group_norm_groups, h)(x));
  }
  Tensor extra = Conv2d(g, "input_proj.3.0", r.layer4.dim(1), h, 3, Conv2dOptions::square(2, 1))(r.layer4);
  maps.push_back(GroupNorm(g, "input_proj.3.1", c.group_norm_groups, h)(extra));

  // Flatten the levels to tokens, each with its sine position embedding plus the level's learned embedding.
  Tensor level_embed = g.parameter("transformer.level_embed", {c.levels, h}, Init::normal(0.0, 1.0));
  STPoseOutputs out;
  std::vector<Tensor> tokens, positions;
  for (size_t l = 0; l < maps.size(); ++l) {
    const int64_t mh = maps[l].dim(2), mw = maps[l].dim(3);
    out.shapes.push_back({mh, mw});
    tokens.push_back(transpose(reshape(maps[l], {b, h, mh * mw}), 1, 2));
    Tensor pe = sine_position_embedding_2d(g, mh, mw, h, {.normalize = true, .offset = -0.5});
    positions.push_back(add(pe, slice(level_embed, 0, int64_t(l), int64_t(l) + 1)));
  }
  Tensor src = concat(tokens, 1);
  out.tokens = src.dim(1);
  Tensor pos = expand(reshape(concat(positions, 0), {1, out.tokens, h}), {b, out.tokens, h});
  out.memory = build_stpose_encoder(g, src, pos, out.shapes, c, &out.kept_tokens);

  // Box queries: Deformable DETR's two-stage form, pos_trans + pos_trans_norm split into position and content.
  Tensor query = LayerNorm(g, "transformer.pos_trans_norm", 2 * h)(
      Linear(g, "transformer.pos_trans", 2 * h, 2 * h)(in.box_embedding));
  Tensor query_pos = slice(query, -1, 0, h), tgt = slice(query, -1, h, 2 * h);
  Tensor reference = expand(reshape(in.boxes, {b, q, 1, 4}), {b, q, c.levels, 4});
  Tensor mean = g.constant("translation_mean", {3}, {c.translation_mean.begin(), c.translation_mean.end()});
  Tensor spread = g.constant("translation_std", {3}, {c.translation_std.begin(), c.translation_std.end()});
  const int64_t classes = c.class_specific ? c.classes : 1;
  for (int l = 0; l < c.decoder_layers; ++l) {
    const std::string n = std::to_string(l);
    tgt = DeformableDecoderLayer(g, "transformer.decoder.layers." + n, layer_config(c))(tgt, query_pos, reference,
                                                                                        out.memory, out.shapes,
                                                                                        in.query_mask);
    Tensor t = head_mlp(g, "translation_head." + n, tgt, h, 3 * classes);
    Tensor r6 = head_mlp(g, "rotation_head." + n, tgt, h, 6 * classes);
    if (c.class_specific) {
      t = pick_class(t, in.class_onehot, classes, 3);
      r6 = pick_class(r6, in.class_onehot, classes, 6);
    }
    out.translation_z.push_back(t);
    out.translation.push_back(add(mul(t, spread), mean));
    out.rotation.push_back(rotation_matrix_from_6d(r6));
  }
  return out;
}

std::vector<std::string> stpose_trainable_parameters(const Graph& g, const STPoseConfig& c) {
  std::vector<std::string> names;
  for (const Tensor& t : g.parameter_tensors())
    if (g.grad(t).valid() && (c.dcn || t.name().find("sampling_offsets") == std::string::npos))
      names.push_back(t.name());
  return names;
}

}  // namespace vkp
