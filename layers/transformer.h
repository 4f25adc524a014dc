#pragma once
// nn.TransformerEncoderLayer and nn.TransformerDecoderLayer (Vaswani et al. 2017, section 3.1), batch-first, with
// PyTorch's parameter names so state dicts load unchanged, plus DETR's positional embeddings (Carion et al. 2020):
// `pos` is added to the queries and keys of an attention, never to its values.
//
// Post-norm (norm_first = false, PyTorch's default and the original Transformer):
//   x = norm1(x + dropout1(self_attn(x)));  x = norm2(x + dropout2(ffn(x)))
// Pre-norm (norm_first = true, ViT and most later models):
//   x = x + dropout1(self_attn(norm1(x)));  x = x + dropout2(ffn(norm2(x)))
// with ffn(x) = linear2(dropout(act(linear1(x)))). The decoder adds cross attention to `memory`
// (multihead_attn, norm2, dropout2) before the FFN, which then uses norm3 and dropout3.
// Dropout is on sublayer outputs and inside the FFN, and is active only when the graph is training; unlike
// PyTorch there is no dropout on the attention weights.
//
// Masks follow layers/ops/attention.h: key-padding masks are f32 [B, L] with 0 for a padded key (the opposite
// of PyTorch's boolean sense); attention masks are additive ([Lq, Lk], or anything broadcasting to
// [B, H, Lq, Lk]).
//
//   TransformerEncoderLayer enc(g, "encoder.layers.0", {.d_model = 256, .nhead = 8, .norm_first = true});
//   Tensor y = enc(src, {.pos = pos, .key_padding_mask = keep});
#include <cstdint>
#include <string>

#include "layers/linear.h"
#include "layers/ops/attention.h"
#include "layers/ops/eltwise.h"
#include "runtime/graph.h"

namespace vkp {

// nn.LayerNorm over the last axis: <name>.weight (ones) and <name>.bias (zeros), both [C].
class LayerNorm {
 public:
  LayerNorm(Graph& g, const std::string& name, int64_t channels, float eps = 1e-5f);
  Tensor operator()(Tensor x) const;

  Tensor weight, bias;
  float eps = 1e-5f;
};

// PyTorch's defaults except batch_first, which is always true here.
struct TransformerLayerConfig {
  int64_t d_model = 512;
  int64_t nhead = 8;
  int64_t dim_feedforward = 2048;
  float dropout = 0.1f;
  Activation activation = Activation::ReLU;  // ReLU or GELU
  float layer_norm_eps = 1e-5f;
  bool norm_first = false;  // true: pre-norm
  bool bias = true;         // biases of every linear and attention projection
};

// Optional inputs of an encoder layer; every one may be left invalid.
struct EncoderLayerInputs {
  Tensor pos;               // added to queries and keys: [B, L, E] or anything broadcasting to it ([L, E])
  Tensor key_padding_mask;  // [B, L], f32: 0 masks the key (src_key_padding_mask)
  Tensor attn_mask;         // additive (src_mask)
};

class TransformerEncoderLayer {
 public:
  // Declares <name>.self_attn.{in_proj_weight, in_proj_bias, out_proj.weight, out_proj.bias},
  // <name>.linear1.*, <name>.linear2.*, <name>.norm1.*, <name>.norm2.* with PyTorch's initialization.
  TransformerEncoderLayer(Graph& g, const std::string& name, const TransformerLayerConfig& config);

  // src [B, L, E] -> [B, L, E].
  Tensor operator()(Tensor src, const EncoderLayerInputs& inputs = {}) const;

  std::string name;
  TransformerLayerConfig config;
  MultiheadAttention self_attn;
  Linear linear1, linear2;
  LayerNorm norm1, norm2;
};

// Optional inputs of a decoder layer; every one may be left invalid.
struct DecoderLayerInputs {
  Tensor query_pos;                // added to the target's queries and keys (self) and queries (cross): [B, Lt, E]
  Tensor pos;                      // added to the memory's keys (cross attention): [B, Lm, E]
  Tensor tgt_key_padding_mask;     // [B, Lt], f32, 0 masks
  Tensor memory_key_padding_mask;  // [B, Lm], f32, 0 masks
  Tensor tgt_mask;                 // additive, self attention (a causal mask, say)
  Tensor memory_mask;              // additive, cross attention
};

class TransformerDecoderLayer {
 public:
  // The encoder layer's parameters plus <name>.multihead_attn.* and <name>.norm3.*.
  TransformerDecoderLayer(Graph& g, const std::string& name, const TransformerLayerConfig& config);

  // tgt [B, Lt, E], memory [B, Lm, E] -> [B, Lt, E].
  Tensor operator()(Tensor tgt, Tensor memory, const DecoderLayerInputs& inputs = {}) const;

  std::string name;
  TransformerLayerConfig config;
  MultiheadAttention self_attn, multihead_attn;
  Linear linear1, linear2;
  LayerNorm norm1, norm2, norm3;
};

}  // namespace vkp
