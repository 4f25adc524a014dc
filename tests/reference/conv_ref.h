#pragma once
// Float64 CPU reference of conv2d (NCHW, weight [O, C / groups, KH, KW], PyTorch semantics) for the op tests.
#include <cmath>
#include <vector>

#include "layers/ops/conv.h"
#include "reference/matmul_ref.h"
#include "runtime/tensor.h"

namespace vkp::ref {

inline int64_t conv_out_size(int64_t in, int64_t k, int stride, int pad, int dilation) {
  return (in + 2 * pad - dilation * (k - 1) - 1) / stride + 1;
}

// y [N, O, OH, OW] = act(conv(x, w) + bias); `bias` empty for none.
inline Values conv2d(const Values& x, const Shape& xs, const Values& w, const Shape& ws, const Values& bias,
                     const Conv2dOptions& o, Activation act = Activation::None) {
  int64_t n = xs[0], c = xs[1], h = xs[2], wd = xs[3];
  int64_t oc = ws[0], cg = ws[1], kh = ws[2], kw = ws[3];
  int64_t og = oc / o.groups;
  int64_t oh = conv_out_size(h, kh, o.stride_h, o.pad_h, o.dilation_h);
  int64_t ow = conv_out_size(wd, kw, o.stride_w, o.pad_w, o.dilation_w);
  Values y(size_t(n * oc * oh * ow));
  for (int64_t b = 0; b < n; ++b)
    for (int64_t k = 0; k < oc; ++k) {
      int64_t g = k / og;
      for (int64_t i = 0; i < oh; ++i)
        for (int64_t j = 0; j < ow; ++j) {
          double s = bias.empty() ? 0.0 : bias[size_t(k)];
          for (int64_t ci = 0; ci < cg; ++ci)
            for (int64_t u = 0; u < kh; ++u) {
              int64_t ih = i * o.stride_h - o.pad_h + u * o.dilation_h;
              if (ih < 0 || ih >= h) continue;
              for (int64_t v = 0; v < kw; ++v) {
                int64_t iw = j * o.stride_w - o.pad_w + v * o.dilation_w;
                if (iw < 0 || iw >= wd) continue;
                s += x[size_t(((b * c + g * cg + ci) * h + ih) * wd + iw)] *
                     w[size_t(((k * cg + ci) * kh + u) * kw + v)];
              }
            }
          y[size_t(((b * oc + k) * oh + i) * ow + j)] = activation(act, s);
        }
    }
  return y;
}

}  // namespace vkp::ref
