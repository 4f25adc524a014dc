#pragma once
// Float64 references for nn.TransformerEncoderLayer / nn.TransformerDecoderLayer (batch_first, dropout off) with
// DETR's positional embeddings, and for the ViT encoder of models/vit.h. Parameters are looked up by their
// PyTorch names in a map, so a test also checks that the modules declare those names.
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "reference/attention_ref.h"
#include "reference/position_embedding_ref.h"

namespace vkp::ref {

using ParamMap = std::map<std::string, Values>;

inline const Values& param(const ParamMap& p, const std::string& name) {
  auto it = p.find(name);
  if (it == p.end()) throw std::runtime_error("reference: no parameter named " + name);
  return it->second;
}

// Over the last axis of `cols` entries; biased variance, as PyTorch.
inline Values layer_norm(const Values& x, int64_t cols, const Values& gamma, const Values& beta, double eps) {
  Values y(x.size());
  for (size_t base = 0; base < x.size(); base += size_t(cols)) {
    double mean = 0, var = 0;
    for (int64_t c = 0; c < cols; ++c) mean += x[base + size_t(c)];
    mean /= double(cols);
    for (int64_t c = 0; c < cols; ++c) var += (x[base + size_t(c)] - mean) * (x[base + size_t(c)] - mean);
    var /= double(cols);
    double rstd = 1.0 / std::sqrt(var + eps);
    for (int64_t c = 0; c < cols; ++c)
      y[base + size_t(c)] = (x[base + size_t(c)] - mean) * rstd * gamma[size_t(c)] + beta[size_t(c)];
  }
  return y;
}

inline Values layer_norm(const ParamMap& p, const std::string& name, const Values& x, int64_t cols, double eps) {
  return layer_norm(x, cols, param(p, name + ".weight"), param(p, name + ".bias"), eps);
}

inline Values plus(const Values& a, const Values& b) {
  Values y(a);
  for (size_t i = 0; i < y.size(); ++i) y[i] += b[i];
  return y;
}

// b broadcast over the leading axis of a: a [n * b.size()], b [b.size()].
inline Values plus_rows(const Values& a, const Values& b) {
  Values y(a);
  for (size_t i = 0; i < y.size(); ++i) y[i] += b[i % b.size()];
  return y;
}

inline double gelu(double x) { return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0))); }

struct LayerDims {
  int64_t batch, d_model, nhead, dim_feedforward;
  bool gelu = false;  // else ReLU
  bool norm_first = false;
  double eps = 1e-5;
};

inline Values feed_forward(const ParamMap& p, const std::string& name, const Values& x, const LayerDims& d) {
  int64_t rows = int64_t(x.size()) / d.d_model;
  Values h = linear(x, rows, d.d_model, param(p, name + ".linear1.weight"), param(p, name + ".linear1.bias"), 0,
                    d.dim_feedforward);
  for (double& v : h) v = d.gelu ? gelu(v) : std::max(v, 0.0);
  return linear(h, rows, d.dim_feedforward, param(p, name + ".linear2.weight"), param(p, name + ".linear2.bias"), 0,
                d.d_model);
}

// Optional attention inputs: pos vectors have the full [B, L, E] shape (or are empty).
struct AttentionInputs {
  const Values* key_keep = nullptr;  // [B, Lk]
  const Values* mask = nullptr;      // additive
  Shape mask_shape;
};

inline Values mha(const ParamMap& p, const std::string& name, const Values& q, const Values& k, const Values& v,
                  int64_t lq, int64_t lk, const LayerDims& d, const AttentionInputs& a) {
  return multihead_attention(q, k, v, param(p, name + ".in_proj_weight"), param(p, name + ".in_proj_bias"),
                             param(p, name + ".out_proj.weight"), param(p, name + ".out_proj.bias"), d.batch, lq, lk,
                             d.d_model, d.nhead, false, a.key_keep, a.mask, a.mask_shape);
}

inline Values add_pos(const Values& x, const Values& pos) { return pos.empty() ? x : plus(x, pos); }

// src [B, L, E].
inline Values encoder_layer(const ParamMap& p, const std::string& name, const Values& src, int64_t len,
                            const LayerDims& d, const Values& pos = {}, const AttentionInputs& a = {}) {
  auto sa = [&](const Values& x) {
    Values qk = add_pos(x, pos);
    return mha(p, name + ".self_attn", qk, qk, x, len, len, d, a);
  };
  Values x = src;
  if (d.norm_first) {
    x = plus(x, sa(layer_norm(p, name + ".norm1", x, d.d_model, d.eps)));
    x = plus(x, feed_forward(p, name, layer_norm(p, name + ".norm2", x, d.d_model, d.eps), d));
  } else {
    x = layer_norm(p, name + ".norm1", plus(x, sa(x)), d.d_model, d.eps);
    x = layer_norm(p, name + ".norm2", plus(x, feed_forward(p, name, x, d)), d.d_model, d.eps);
  }
  return x;
}

// tgt [B, Lt, E], memory [B, Lm, E].
inline Values decoder_layer(const ParamMap& p, const std::string& name, const Values& tgt, const Values& memory,
                            int64_t lt, int64_t lm, const LayerDims& d, const Values& query_pos = {},
                            const Values& pos = {}, const AttentionInputs& self_inputs = {},
                            const AttentionInputs& cross_inputs = {}) {
  auto sa = [&](const Values& x) {
    Values qk = add_pos(x, query_pos);
    return mha(p, name + ".self_attn", qk, qk, x, lt, lt, d, self_inputs);
  };
  auto ca = [&](const Values& x) {
    return mha(p, name + ".multihead_attn", add_pos(x, query_pos), add_pos(memory, pos), memory, lt, lm, d,
               cross_inputs);
  };
  auto ln = [&](const char* norm, const Values& x) { return layer_norm(p, name + "." + norm, x, d.d_model, d.eps); };
  Values x = tgt;
  if (d.norm_first) {
    x = plus(x, sa(ln("norm1", x)));
    x = plus(x, ca(ln("norm2", x)));
    x = plus(x, feed_forward(p, name, ln("norm3", x), d));
  } else {
    x = ln("norm1", plus(x, sa(x)));
    x = ln("norm2", plus(x, ca(x)));
    x = ln("norm3", plus(x, feed_forward(p, name, x, d)));
  }
  return x;
}

struct VitDims {
  int64_t batch, tokens, depth, width, mlp_dim, heads;
  double eps = 1e-5;
};

// tokens [N, T, C] -> the whole normalized sequence [N, 1 + T, C] (class token first).
inline Values vit(const ParamMap& p, const std::string& prefix, const Values& tokens, const VitDims& v) {
  int64_t len = v.tokens + 1, c = v.width;
  const Values& cls = param(p, prefix + "cls_token");
  Values pe = sine_table_1d(len, c);
  Values x(size_t(v.batch * len * c));
  for (int64_t n = 0; n < v.batch; ++n)
    for (int64_t t = 0; t < len; ++t)
      for (int64_t k = 0; k < c; ++k)
        x[size_t((n * len + t) * c + k)] =
            (t == 0 ? cls[size_t(k)] : tokens[size_t((n * v.tokens + t - 1) * c + k)]) + pe[size_t(t * c + k)];
  LayerDims d{v.batch, c, v.heads, v.mlp_dim, true, true, v.eps};
  for (int64_t b = 0; b < v.depth; ++b) x = encoder_layer(p, prefix + "blocks." + std::to_string(b), x, len, d);
  return layer_norm(p, prefix + "norm", x, c, v.eps);
}

}  // namespace vkp::ref
