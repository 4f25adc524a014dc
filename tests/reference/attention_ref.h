#pragma once
// Float64 references for sparsemax, scaled dot-product attention (softmax and sparsemax) and multi-head
// attention, with the library's masking convention: a key is masked when its key-padding flag is 0 or its
// score (after the additive mask) is <= -1e30, masked keys weigh exactly 0, and a query row whose keys are all
// masked outputs zeros.
#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;

constexpr double kMaskedScore = -1e30;

// Sparsemax of the entries of z[0..n) whose `kept` flag is set (all when kept is empty), by sorting: with
// z_(1) >= z_(2) >= ..., k* = max{k : 1 + k z_(k) > sum_{j<=k} z_(j)}, tau = (sum_{j<=k*} z_(j) - 1) / k*.
// The other entries get 0; with none kept, every entry is 0.
inline void sparsemax_row(const double* z, double* p, int64_t n, const std::vector<bool>& kept = {}) {
  std::vector<double> sorted;
  for (int64_t i = 0; i < n; ++i)
    if (kept.empty() || kept[size_t(i)]) sorted.push_back(z[i]);
  std::sort(sorted.begin(), sorted.end(), std::greater<>());
  double cumsum = 0, tau = 0;
  for (size_t k = 0; k < sorted.size(); ++k) {
    cumsum += sorted[k];
    if (1.0 + double(k + 1) * sorted[k] > cumsum) tau = (cumsum - 1.0) / double(k + 1);
  }
  for (int64_t i = 0; i < n; ++i)
    p[i] = sorted.empty() || !(kept.empty() || kept[size_t(i)]) ? 0.0 : std::max(z[i] - tau, 0.0);
}

inline Values sparsemax(const Values& z, int64_t cols) {
  Values p(z.size());
  for (size_t base = 0; base < z.size(); base += size_t(cols)) sparsemax_row(&z[base], &p[base], cols);
  return p;
}

struct AttentionDims {
  int64_t batch, heads, lq, lk, d, dv;
};

// Row-major offset of (b, h, i, j) in an additive mask of shape `mask_shape`: numpy broadcasting against
// [B, H, Lq, Lk], or [B*H, Lq, Lk] as nn.MultiheadAttention's 3-D attn_mask.
inline int64_t mask_offset(const Shape& mask_shape, const AttentionDims& s, int64_t b, int64_t h, int64_t i,
                           int64_t j) {
  Shape m = mask_shape;
  if (m.size() == 3 && s.batch > 1 && m[0] == s.batch * s.heads) m = {s.batch, s.heads, m[1], m[2]};
  while (m.size() < 4) m.insert(m.begin(), 1);
  int64_t coord[4] = {b, h, i, j}, offset = 0;
  for (size_t d = 0; d < 4; ++d) offset = offset * m[d] + (m[d] == 1 ? 0 : coord[d]);
  return offset;
}

// q [B, H, Lq, D], k [B, H, Lk, D], v [B, H, Lk, Dv] -> [B, H, Lq, Dv]. key_keep [B, Lk] and mask may be null.
inline Values attention(const Values& q, const Values& k, const Values& v, const AttentionDims& s, double scale,
                        bool sparse, const Values* key_keep = nullptr, const Values* mask = nullptr,
                        const Shape& mask_shape = {}) {
  Values out(size_t(s.batch * s.heads * s.lq * s.dv), 0.0);
  std::vector<double> scores(size_t(s.lk)), weights(size_t(s.lk));
  std::vector<bool> kept(size_t(s.lk));
  for (int64_t b = 0; b < s.batch; ++b)
    for (int64_t h = 0; h < s.heads; ++h)
      for (int64_t i = 0; i < s.lq; ++i) {
        int64_t bh = b * s.heads + h;
        const double* qi = &q[size_t((bh * s.lq + i) * s.d)];
        bool any = false;
        double top = -INFINITY;
        for (int64_t j = 0; j < s.lk; ++j) {
          const double* kj = &k[size_t((bh * s.lk + j) * s.d)];
          double dot = 0;
          for (int64_t c = 0; c < s.d; ++c) dot += qi[c] * kj[c];
          double sc = dot * scale;
          if (mask) sc += (*mask)[size_t(mask_offset(mask_shape, s, b, h, i, j))];
          bool keep = (!key_keep || (*key_keep)[size_t(b * s.lk + j)] != 0.0) && sc > kMaskedScore;
          scores[size_t(j)] = sc;
          kept[size_t(j)] = keep;
          if (keep) any = true, top = std::max(top, sc);
        }
        if (!any) continue;  // every key masked: zeros
        if (sparse) {
          sparsemax_row(scores.data(), weights.data(), s.lk, kept);
        } else {
          double total = 0;
          for (int64_t j = 0; j < s.lk; ++j)
            total += weights[size_t(j)] = kept[size_t(j)] ? std::exp(scores[size_t(j)] - top) : 0.0;
          for (double& w : weights) w /= total;
        }
        double* oi = &out[size_t((bh * s.lq + i) * s.dv)];
        for (int64_t j = 0; j < s.lk; ++j)
          for (int64_t c = 0; c < s.dv; ++c) oi[c] += weights[size_t(j)] * v[size_t((bh * s.lk + j) * s.dv + c)];
      }
  return out;
}

// x [rows, in] times w[w_row0 .. w_row0 + out)^T plus b[w_row0 ..] (w is [*, in]).
inline Values linear(const Values& x, int64_t rows, int64_t in, const Values& w, const Values& b, int64_t w_row0,
                     int64_t out) {
  Values y(size_t(rows * out));
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t o = 0; o < out; ++o) {
      double acc = b.empty() ? 0.0 : b[size_t(w_row0 + o)];
      for (int64_t c = 0; c < in; ++c) acc += x[size_t(r * in + c)] * w[size_t((w_row0 + o) * in + c)];
      y[size_t(r * out + o)] = acc;
    }
  return y;
}

// [B, L, H, Dh] -> [B, H, L, Dh] (forward) or back (inverse).
inline Values split_heads(const Values& x, int64_t batch, int64_t len, int64_t heads, int64_t dh, bool inverse) {
  Values y(x.size());
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t l = 0; l < len; ++l)
      for (int64_t h = 0; h < heads; ++h)
        for (int64_t c = 0; c < dh; ++c) {
          size_t blhc = size_t(((b * len + l) * heads + h) * dh + c),
                 bhlc = size_t(((b * heads + h) * len + l) * dh + c);
          y[inverse ? blhc : bhlc] = x[inverse ? bhlc : blhc];
        }
  return y;
}

// nn.MultiheadAttention(batch_first=True): query [B, Lq, E], key / value [B, Lk, E], in_proj_weight [3E, E],
// in_proj_bias [3E], out_proj weight [E, E] and bias [E] (either bias may be empty).
inline Values multihead_attention(const Values& query, const Values& key, const Values& value, const Values& in_w,
                                  const Values& in_b, const Values& out_w, const Values& out_b, int64_t batch,
                                  int64_t lq, int64_t lk, int64_t embed, int64_t heads, bool sparse = false,
                                  const Values* key_keep = nullptr, const Values* mask = nullptr,
                                  const Shape& mask_shape = {}) {
  int64_t dh = embed / heads;
  Values q = split_heads(linear(query, batch * lq, embed, in_w, in_b, 0, embed), batch, lq, heads, dh, false);
  Values k = split_heads(linear(key, batch * lk, embed, in_w, in_b, embed, embed), batch, lk, heads, dh, false);
  Values v = split_heads(linear(value, batch * lk, embed, in_w, in_b, 2 * embed, embed), batch, lk, heads, dh, false);
  AttentionDims s{batch, heads, lq, lk, dh, dh};
  Values o = attention(q, k, v, s, 1.0 / std::sqrt(double(dh)), sparse, key_keep, mask, mask_shape);
  return linear(split_heads(o, batch, lq, heads, dh, true), batch * lq, embed, out_w, out_b, 0, embed);
}

}  // namespace vkp::ref
