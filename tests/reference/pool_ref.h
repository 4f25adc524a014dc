#pragma once
// Float64 references of the NCHW pooling and resizing ops, written from PyTorch's definitions.
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;

struct PoolWindow {
  int64_t kernel_h, kernel_w, stride_h, stride_w, pad_h = 0, pad_w = 0, dilation_h = 1, dilation_w = 1;
  bool ceil_mode = false;
};

// torch's pooling_output_shape.
inline int64_t pooled_size(int64_t in, int64_t kernel, int64_t stride, int64_t pad, int64_t dilation, bool ceil_mode) {
  double span = double(in + 2 * pad - dilation * (kernel - 1) - 1);
  int64_t out = int64_t(ceil_mode ? std::ceil(span / double(stride)) : std::floor(span / double(stride))) + 1;
  if (ceil_mode && (out - 1) * stride >= in + pad) --out;
  return out;
}

inline Shape pooled_shape(const Shape& s, const PoolWindow& w) {
  return {s[0], s[1], pooled_size(s[2], w.kernel_h, w.stride_h, w.pad_h, w.dilation_h, w.ceil_mode),
          pooled_size(s[3], w.kernel_w, w.stride_w, w.pad_w, w.dilation_w, w.ceil_mode)};
}

inline Values max_pool2d(const Values& x, const Shape& s, const PoolWindow& w) {
  Shape o = pooled_shape(s, w);
  Values y;
  for (int64_t p = 0; p < s[0] * s[1]; ++p)
    for (int64_t oh = 0; oh < o[2]; ++oh)
      for (int64_t ow = 0; ow < o[3]; ++ow) {
        double best = -std::numeric_limits<double>::infinity();
        for (int64_t kh = 0; kh < w.kernel_h; ++kh)
          for (int64_t kw = 0; kw < w.kernel_w; ++kw) {
            int64_t ih = oh * w.stride_h - w.pad_h + kh * w.dilation_h;
            int64_t iw = ow * w.stride_w - w.pad_w + kw * w.dilation_w;
            if (ih >= 0 && ih < s[2] && iw >= 0 && iw < s[3])
              best = std::max(best, x[size_t((p * s[2] + ih) * s[3] + iw)]);
          }
        y.push_back(best);
      }
  return y;
}

// PyTorch's avg_pool2d: the window is clipped to the padded input first (that count is the divisor with
// count_include_pad), then to the input.
inline Values avg_pool2d(const Values& x, const Shape& s, const PoolWindow& w, bool count_include_pad) {
  Shape o = pooled_shape(s, w);
  Values y;
  for (int64_t p = 0; p < s[0] * s[1]; ++p)
    for (int64_t oh = 0; oh < o[2]; ++oh)
      for (int64_t ow = 0; ow < o[3]; ++ow) {
        int64_t h0 = oh * w.stride_h - w.pad_h, w0 = ow * w.stride_w - w.pad_w;
        int64_t h1 = std::min(h0 + w.kernel_h, s[2] + w.pad_h), w1 = std::min(w0 + w.kernel_w, s[3] + w.pad_w);
        int64_t padded = (h1 - h0) * (w1 - w0);
        h0 = std::max<int64_t>(h0, 0), w0 = std::max<int64_t>(w0, 0);
        h1 = std::min(h1, s[2]), w1 = std::min(w1, s[3]);
        double sum = 0;
        for (int64_t ih = h0; ih < h1; ++ih)
          for (int64_t iw = w0; iw < w1; ++iw) sum += x[size_t((p * s[2] + ih) * s[3] + iw)];
        y.push_back(sum / double(count_include_pad ? padded : (h1 - h0) * (w1 - w0)));
      }
  return y;
}

inline Values adaptive_avg_pool2d(const Values& x, const Shape& s, int64_t out_h, int64_t out_w) {
  Values y;
  auto start = [](int64_t o, int64_t in, int64_t out) { return int64_t(std::floor(double(o * in) / double(out))); };
  auto end = [](int64_t o, int64_t in, int64_t out) { return int64_t(std::ceil(double((o + 1) * in) / double(out))); };
  for (int64_t p = 0; p < s[0] * s[1]; ++p)
    for (int64_t oh = 0; oh < out_h; ++oh)
      for (int64_t ow = 0; ow < out_w; ++ow) {
        double sum = 0;
        int64_t count = 0;
        for (int64_t ih = start(oh, s[2], out_h); ih < end(oh, s[2], out_h); ++ih)
          for (int64_t iw = start(ow, s[3], out_w); iw < end(ow, s[3], out_w); ++iw, ++count)
            sum += x[size_t((p * s[2] + ih) * s[3] + iw)];
        y.push_back(sum / double(count));
      }
  return y;
}

// interpolate(mode='bilinear'): source coordinate src = o * (in - 1) / (out - 1) with align_corners (0 for a
// single output), else (o + 0.5) * in / out - 0.5 clamped below at 0; taps floor(src) and the next (not past
// the edge).
inline Values resize_bilinear(const Values& x, const Shape& s, int64_t out_h, int64_t out_w, bool align_corners) {
  struct Tap {
    int64_t lo, hi;
    double frac;
  };
  auto taps = [align_corners](int64_t in, int64_t out) {
    std::vector<Tap> t;
    for (int64_t o = 0; o < out; ++o) {
      double src = align_corners ? (out > 1 ? double(o) * double(in - 1) / double(out - 1) : 0.0)
                                 : std::max((double(o) + 0.5) * double(in) / double(out) - 0.5, 0.0);
      int64_t lo = std::min(int64_t(std::floor(src)), in - 1);
      t.push_back({lo, std::min(lo + 1, in - 1), src - double(lo)});
    }
    return t;
  };
  std::vector<Tap> rows = taps(s[2], out_h), cols = taps(s[3], out_w);
  Values y;
  for (int64_t p = 0; p < s[0] * s[1]; ++p)
    for (const Tap& r : rows)
      for (const Tap& c : cols) {
        auto at = [&](int64_t ih, int64_t iw) { return x[size_t((p * s[2] + ih) * s[3] + iw)]; };
        y.push_back((1 - r.frac) * ((1 - c.frac) * at(r.lo, c.lo) + c.frac * at(r.lo, c.hi)) +
                    r.frac * ((1 - c.frac) * at(r.hi, c.lo) + c.frac * at(r.hi, c.hi)));
      }
  return y;
}

}  // namespace vkp::ref
