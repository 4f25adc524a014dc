#include "layers/transformer.h"

#include "layers/ops/dropout.h"
#include "layers/ops/norm.h"
#include "runtime/error.h"

namespace vkp {

namespace {

// Checks the options every layer shares, naming the layer.
const TransformerLayerConfig& checked(const std::string& layer, const TransformerLayerConfig& c) {
  if (c.d_model <= 0 || c.nhead <= 0 || c.d_model % c.nhead != 0)
    fail("transformer layer '{}': d_model {} must be a positive multiple of nhead {}", layer, c.d_model, c.nhead);
  if (c.dim_feedforward <= 0)
    fail("transformer layer '{}': dim_feedforward {} must be positive", layer, c.dim_feedforward);
  if (c.activation != Activation::ReLU && c.activation != Activation::GELU)
    fail("transformer layer '{}': the feed-forward activation must be relu or gelu, is {}", layer,
         activation_name(c.activation));
  if (!(c.dropout >= 0.0f && c.dropout < 1.0f))
    fail("transformer layer '{}': dropout {} must be in [0, 1)", layer, c.dropout);
  return c;
}

// x must be [B, L, d_model].
void check_sequence(const std::string& layer, const char* what, const Tensor& x, int64_t d_model) {
  if (!x.valid()) fail("transformer layer '{}': {} is not a valid tensor", layer, what);
  if (x.rank() != 3 || x.dim(2) != d_model)
    fail("transformer layer '{}': {} '{}' has shape {}, expected [B, L, E] with E = d_model = {}", layer, what,
         x.name(), shape_str(x.shape()), d_model);
}

Tensor with_pos(Tensor x, Tensor pos) { return pos.valid() ? add(x, pos) : x; }

// linear2(dropout(act(linear1(x)))): the activation rides in linear1's epilogue (GELU as its own op, see linear()).
Tensor feed_forward(const Linear& linear1, const Linear& linear2, const TransformerLayerConfig& c, Tensor x) {
  return linear2(dropout(linear1(x, c.activation), c.dropout));
}

}  // namespace

LayerNorm::LayerNorm(Graph& g, const std::string& name, int64_t channels, float eps_) : eps(eps_) {
  if (channels <= 0) fail("LayerNorm '{}': {} channels must be positive", name, channels);
  weight = g.parameter(name + ".weight", {channels}, Init::constant(1.0));
  bias = g.parameter(name + ".bias", {channels}, Init::zeros());
}

Tensor LayerNorm::operator()(Tensor x) const { return layer_norm(x, weight, bias, eps); }

TransformerEncoderLayer::TransformerEncoderLayer(Graph& g, const std::string& name_, const TransformerLayerConfig& c)
    : name(name_),
      config(checked(name_, c)),
      self_attn(g, name_ + ".self_attn", c.d_model, c.nhead, c.bias),
      linear1(g, name_ + ".linear1", c.d_model, c.dim_feedforward, c.bias),
      linear2(g, name_ + ".linear2", c.dim_feedforward, c.d_model, c.bias),
      norm1(g, name_ + ".norm1", c.d_model, c.layer_norm_eps),
      norm2(g, name_ + ".norm2", c.d_model, c.layer_norm_eps) {}

Tensor TransformerEncoderLayer::operator()(Tensor src, const EncoderLayerInputs& in) const {
  check_sequence(name, "src", src, config.d_model);
  const float p = config.dropout;
  // q = k = x + pos, v = x; without pos all three are x and the projection is one GEMM.
  auto self_attention = [&](Tensor x) {
    Tensor qk = with_pos(x, in.pos);
    return dropout(self_attn(qk, qk, x, in.key_padding_mask, in.attn_mask), p);
  };
  auto ffn = [&](Tensor x) { return dropout(feed_forward(linear1, linear2, config, x), p); };
  Tensor x = src;
  if (config.norm_first) {
    x = add(x, self_attention(norm1(x)));
    x = add(x, ffn(norm2(x)));
  } else {
    x = norm1(add(x, self_attention(x)));
    x = norm2(add(x, ffn(x)));
  }
  return x;
}

TransformerDecoderLayer::TransformerDecoderLayer(Graph& g, const std::string& name_, const TransformerLayerConfig& c)
    : name(name_),
      config(checked(name_, c)),
      self_attn(g, name_ + ".self_attn", c.d_model, c.nhead, c.bias),
      multihead_attn(g, name_ + ".multihead_attn", c.d_model, c.nhead, c.bias),
      linear1(g, name_ + ".linear1", c.d_model, c.dim_feedforward, c.bias),
      linear2(g, name_ + ".linear2", c.dim_feedforward, c.d_model, c.bias),
      norm1(g, name_ + ".norm1", c.d_model, c.layer_norm_eps),
      norm2(g, name_ + ".norm2", c.d_model, c.layer_norm_eps),
      norm3(g, name_ + ".norm3", c.d_model, c.layer_norm_eps) {}

Tensor TransformerDecoderLayer::operator()(Tensor tgt, Tensor memory, const DecoderLayerInputs& in) const {
  check_sequence(name, "tgt", tgt, config.d_model);
  check_sequence(name, "memory", memory, config.d_model);
  if (memory.dim(0) != tgt.dim(0))
    fail("transformer layer '{}': memory {} and tgt {} differ in batch size", name, shape_str(memory.shape()),
         shape_str(tgt.shape()));
  const float p = config.dropout;
  auto self_attention = [&](Tensor x) {
    Tensor qk = with_pos(x, in.query_pos);
    return dropout(self_attn(qk, qk, x, in.tgt_key_padding_mask, in.tgt_mask), p);
  };
  // DETR: queries carry query_pos, the memory's keys carry pos, its values neither.
  auto cross_attention = [&](Tensor x) {
    return dropout(multihead_attn(with_pos(x, in.query_pos), with_pos(memory, in.pos), memory,
                                  in.memory_key_padding_mask, in.memory_mask),
                   p);
  };
  auto ffn = [&](Tensor x) { return dropout(feed_forward(linear1, linear2, config, x), p); };
  Tensor x = tgt;
  if (config.norm_first) {
    x = add(x, self_attention(norm1(x)));
    x = add(x, cross_attention(norm2(x)));
    x = add(x, ffn(norm3(x)));
  } else {
    x = norm1(add(x, self_attention(x)));
    x = norm2(add(x, cross_attention(x)));
    x = norm3(add(x, ffn(x)));
  }
  return x;
}

}  // namespace vkp
