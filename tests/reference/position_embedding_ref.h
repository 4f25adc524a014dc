#pragma once
// Float64 references for the sinusoidal position embeddings: Vaswani's 1-D table and DETR's
// PositionEmbeddingSine written out step by step as its PyTorch code does them (cumulative sums over an all-valid
// mask, dim_t, stacking sines of even and cosines of odd channels).
#include <cmath>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;

// PE(pos, 2i) = sin(pos / 10000^(2i/C)), PE(pos, 2i+1) = cos(pos / 10000^(2i/C)): [length, C].
inline Values sine_table_1d(int64_t length, int64_t channels, double temperature = 10000.0) {
  Values t(size_t(length * channels));
  for (int64_t pos = 0; pos < length; ++pos)
    for (int64_t i = 0; 2 * i < channels; ++i) {
      double angle = double(pos) / std::pow(temperature, double(2 * i) / double(channels));
      t[size_t(pos * channels + 2 * i)] = std::sin(angle);
      if (2 * i + 1 < channels) t[size_t(pos * channels + 2 * i + 1)] = std::cos(angle);
    }
  return t;
}

// DETR's PositionEmbeddingSine(num_pos_feats = C/2) of one H x W image without padding, as [C, H, W].
inline Values detr_sine_2d(int64_t h, int64_t w, int64_t channels, double temperature, bool normalize, double scale,
                           double offset) {
  int64_t npf = channels / 2;
  // y_embed = not_mask.cumsum(1), x_embed = not_mask.cumsum(2)
  Values y_embed(size_t(h * w)), x_embed(size_t(h * w));
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) {
      y_embed[size_t(y * w + x)] = 1.0 + (y > 0 ? y_embed[size_t((y - 1) * w + x)] : 0.0);
      x_embed[size_t(y * w + x)] = 1.0 + (x > 0 ? x_embed[size_t(y * w + x - 1)] : 0.0);
    }
  if (normalize) {
    const double eps = 1e-6;
    Values ys = y_embed, xs = x_embed;
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        y_embed[size_t(y * w + x)] = (ys[size_t(y * w + x)] + offset) / (ys[size_t((h - 1) * w + x)] + eps) * scale;
        x_embed[size_t(y * w + x)] = (xs[size_t(y * w + x)] + offset) / (xs[size_t(y * w + w - 1)] + eps) * scale;
      }
  }
  Values dim_t(static_cast<size_t>(npf));
  for (int64_t i = 0; i < npf; ++i) dim_t[size_t(i)] = std::pow(temperature, double(2 * (i / 2)) / double(npf));
  // pos = cat(pos_y, pos_x).permute(0, 3, 1, 2), each stack(sin(p[0::2]), cos(p[1::2])).flatten(3)
  Values out(size_t(channels * h * w));
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x)
      for (int64_t i = 0; i < npf; ++i) {
        double py = y_embed[size_t(y * w + x)] / dim_t[size_t(i)];
        double px = x_embed[size_t(y * w + x)] / dim_t[size_t(i)];
        out[size_t((i * h + y) * w + x)] = i % 2 == 0 ? std::sin(py) : std::cos(py);
        out[size_t(((npf + i) * h + y) * w + x)] = i % 2 == 0 ? std::sin(px) : std::cos(px);
      }
  return out;
}

}  // namespace vkp::ref
