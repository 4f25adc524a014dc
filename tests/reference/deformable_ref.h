#pragma once
// Float64 references for multi-scale deformable attention (Deformable DETR's ms_deform_attn_core_pytorch:
// grid_sample with align_corners=False and zero padding) and the MSDeformAttn module around it.
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;
using Levels = std::vector<std::pair<int64_t, int64_t>>;  // (H_l, W_l)

struct DeformDims {
  int64_t batch, spatial, heads, dim, queries, levels, points;
};

// Bilinear sample of value[n, level, :, :, m, d] at pixel coordinates (h, w); corners off the map count as 0.
inline double bilinear_sample(const Values& value, const DeformDims& s, int64_t n, int64_t start, int64_t H, int64_t W,
                              int64_t m, int64_t d, double h, double w) {
  if (!(h > -1 && w > -1 && h < double(H) && w < double(W))) return 0.0;
  double hf = std::floor(h), wf = std::floor(w);
  int64_t h0 = int64_t(hf), w0 = int64_t(wf);
  double lh = h - hf, lw = w - wf;
  auto at = [&](int64_t y, int64_t x) {
    if (y < 0 || x < 0 || y >= H || x >= W) return 0.0;
    return value[size_t((((n * s.spatial) + start + y * W + x) * s.heads + m) * s.dim + d)];
  };
  return (1 - lh) * (1 - lw) * at(h0, w0) + (1 - lh) * lw * at(h0, w0 + 1) + lh * (1 - lw) * at(h0 + 1, w0) +
         lh * lw * at(h0 + 1, w0 + 1);
}

// value [N, S, M, D], locations [N, Q, M, L, P, 2] (x, y), weights [N, Q, M, L, P] -> [N, Q, M * D].
inline Values ms_deform_attn(const Values& value, const Levels& levels, const Values& locations, const Values& weights,
                             const DeformDims& s) {
  Values out(size_t(s.batch * s.queries * s.heads * s.dim), 0.0);
  for (int64_t n = 0; n < s.batch; ++n)
    for (int64_t q = 0; q < s.queries; ++q)
      for (int64_t m = 0; m < s.heads; ++m) {
        int64_t start = 0;
        for (int64_t l = 0; l < s.levels; ++l) {
          auto [H, W] = levels[size_t(l)];
          for (int64_t p = 0; p < s.points; ++p) {
            size_t i = size_t((((n * s.queries + q) * s.heads + m) * s.levels + l) * s.points + p);
            double h = locations[2 * i + 1] * double(H) - 0.5, w = locations[2 * i] * double(W) - 0.5;
            for (int64_t d = 0; d < s.dim; ++d)
              out[size_t(((n * s.queries + q) * s.heads + m) * s.dim + d)] +=
                  weights[i] * bilinear_sample(value, s, n, start, H, W, m, d, h, w);
          }
          start += H * W;
        }
      }
  return out;
}

// x [rows, in] . weight[out, in]^T + bias[out].
inline Values linear(const Values& x, const Values& weight, const Values& bias, int64_t in, int64_t out) {
  int64_t rows = int64_t(x.size()) / in;
  Values y(size_t(rows * out));
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t o = 0; o < out; ++o) {
      double acc = bias.empty() ? 0.0 : bias[size_t(o)];
      for (int64_t k = 0; k < in; ++k) acc += x[size_t(r * in + k)] * weight[size_t(o * in + k)];
      y[size_t(r * out + o)] = acc;
    }
  return y;
}

struct MSDeformAttnRefWeights {
  Values sampling_offsets_weight, sampling_offsets_bias, attention_weights_weight, attention_weights_bias;
  Values value_proj_weight, value_proj_bias, output_proj_weight, output_proj_bias;
};

// Deformable DETR's MSDeformAttn.forward: query [N, Lq, C], reference_points [N, Lq, L, 2 or 4 (ref_dim)],
// input_flatten [N, S, C], keep mask [N, S] (1 keeps, 0 zeroes the value; null: none) -> [N, Lq, C].
inline Values ms_deform_attn_module(const Values& query, const Values& reference_points, int64_t ref_dim,
                                    const Values& input_flatten, const Values* keep, const Levels& levels,
                                    const MSDeformAttnRefWeights& w, int64_t batch, int64_t lq, int64_t d_model,
                                    int64_t heads, int64_t points) {
  int64_t L = int64_t(levels.size()), spatial = 0;
  for (auto [h, wd] : levels) spatial += h * wd;
  DeformDims s{batch, spatial, heads, d_model / heads, lq, L, points};
  Values value = linear(input_flatten, w.value_proj_weight, w.value_proj_bias, d_model, d_model);
  if (keep)
    for (size_t i = 0; i < value.size(); ++i) value[i] *= (*keep)[i / size_t(d_model)];
  int64_t samples = heads * L * points;
  Values offsets = linear(query, w.sampling_offsets_weight, w.sampling_offsets_bias, d_model, samples * 2);
  Values logits = linear(query, w.attention_weights_weight, w.attention_weights_bias, d_model, samples);
  Values attention(logits.size());
  int64_t group = L * points;  // softmax over the samples of one (n, q, m)
  for (size_t base = 0; base < logits.size(); base += size_t(group)) {
    double mx = *std::max_element(logits.begin() + long(base), logits.begin() + long(base) + group), sum = 0;
    for (int64_t k = 0; k < group; ++k) sum += std::exp(logits[base + size_t(k)] - mx);
    for (int64_t k = 0; k < group; ++k) attention[base + size_t(k)] = std::exp(logits[base + size_t(k)] - mx) / sum;
  }
  Values locations(offsets.size());
  for (int64_t n = 0; n < batch; ++n)
    for (int64_t q = 0; q < lq; ++q)
      for (int64_t m = 0; m < heads; ++m)
        for (int64_t l = 0; l < L; ++l)
          for (int64_t p = 0; p < points; ++p)
            for (int64_t c = 0; c < 2; ++c) {
              size_t i = size_t(((((n * lq + q) * heads + m) * L + l) * points + p) * 2 + c);
              size_t r = size_t(((n * lq + q) * L + l) * ref_dim);
              double size = c == 0 ? double(levels[size_t(l)].second) : double(levels[size_t(l)].first);
              locations[i] = ref_dim == 2 ? reference_points[r + size_t(c)] + offsets[i] / size
                                          : reference_points[r + size_t(c)] +
                                                offsets[i] / double(points) * reference_points[r + 2 + size_t(c)] * 0.5;
            }
  Values sampled = ms_deform_attn(value, levels, locations, attention, s);
  return linear(sampled, w.output_proj_weight, w.output_proj_bias, d_model, d_model);
}

}  // namespace vkp::ref
