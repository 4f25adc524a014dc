#include "layers/deformable_transformer.h"

#include "layers/ops/dropout.h"
#include "layers/ops/eltwise.h"
#include "runtime/error.h"

namespace vkp {

namespace {

MSDeformAttnConfig attention_config(const DeformableLayerConfig& c) {
  return {.d_model = c.d_model, .n_levels = c.n_levels, .n_heads = c.n_heads, .n_points = c.n_points};
}

void check_tokens(const char* layer, const char* what, const Tensor& t, int64_t d_model) {
  if (!t.valid() || t.rank() != 3 || t.dim(2) != d_model)
    fail("{}: {} must be [N, L, {}], is {}", layer, what, d_model,
         t.valid() ? shape_str(t.shape()) : std::string("invalid"));
}

}  // namespace

DeformableEncoderLayer::DeformableEncoderLayer(Graph& g, const std::string& name, DeformableLayerConfig c)
    : config(c),
      self_attn(g, name + ".self_attn", attention_config(c)),
      norm1(g, name + ".norm1", c.d_model),
      norm2(g, name + ".norm2", c.d_model),
      linear1(g, name + ".linear1", c.d_model, c.d_ffn),
      linear2(g, name + ".linear2", c.d_ffn, c.d_model) {}

Tensor DeformableEncoderLayer::operator()(Tensor src, Tensor pos, Tensor reference_points, Tensor value_map,
                                          const std::vector<SpatialShape>& shapes) const {
  check_tokens("DeformableEncoderLayer", "src", src, config.d_model);
  check_tokens("DeformableEncoderLayer", "value_map", value_map, config.d_model);
  Tensor attended = self_attn(add(src, pos), reference_points, value_map, shapes);
  src = norm1(add(src, dropout(attended, config.dropout)));
  Tensor ffn = linear2(dropout(linear1(src, Activation::ReLU), config.dropout));
  return norm2(add(src, dropout(ffn, config.dropout)));
}

DeformableDecoderLayer::DeformableDecoderLayer(Graph& g, const std::string& name, DeformableLayerConfig c)
    : config(c),
      cross_attn(g, name + ".cross_attn", attention_config(c)),
      norm1(g, name + ".norm1", c.d_model),
      self_attn(g, name + ".self_attn", c.d_model, c.n_heads),
      norm2(g, name + ".norm2", c.d_model),
      linear1(g, name + ".linear1", c.d_model, c.d_ffn),
      linear2(g, name + ".linear2", c.d_ffn, c.d_model),
      norm3(g, name + ".norm3", c.d_model) {}

Tensor DeformableDecoderLayer::operator()(Tensor tgt, Tensor query_pos, Tensor reference_points, Tensor memory,
                                          const std::vector<SpatialShape>& shapes, Tensor query_mask) const {
  check_tokens("DeformableDecoderLayer", "tgt", tgt, config.d_model);
  check_tokens("DeformableDecoderLayer", "memory", memory, config.d_model);
  Tensor q = add(tgt, query_pos);
  tgt = norm2(add(tgt, dropout(self_attn(q, q, tgt, query_mask), config.dropout)));
  Tensor attended = cross_attn(add(tgt, query_pos), reference_points, memory, shapes);
  tgt = norm1(add(tgt, dropout(attended, config.dropout)));
  Tensor ffn = linear2(dropout(linear1(tgt, Activation::ReLU), config.dropout));
  return norm3(add(tgt, dropout(ffn, config.dropout)));
}

}  // namespace vkp
