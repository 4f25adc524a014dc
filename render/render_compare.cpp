#include "render/render_compare.h"

#include <cmath>

#include "layers/ops/conv.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

Tensor gaussian_blur(Tensor x, double sigma) {
  if (sigma <= 0) return x;
  if (x.rank() != 4 || x.dim(1) != 3)
    fail("gaussian_blur: '{}' must be [N, 3, H, W], is {}", x.name(), shape_str(x.shape()));
  Graph& g = x.graph();
  const int radius = std::max(1, int(std::ceil(2.5 * sigma)));
  const int k = 2 * radius + 1;
  std::vector<float> taps(static_cast<size_t>(k), 0.0f);
  double total = 0;
  for (int i = 0; i < k; ++i)
    total += taps[size_t(i)] = float(std::exp(-0.5 * double((i - radius) * (i - radius)) / (sigma * sigma)));
  for (float& t : taps) t = float(t / total);
  std::vector<float> per_channel;
  for (int c = 0; c < 3; ++c) per_channel.insert(per_channel.end(), taps.begin(), taps.end());
  Tensor kx = g.constant(fmt::format("gaussian_blur.x{}", k), {3, 1, 1, k}, per_channel);
  Tensor ky = g.constant(fmt::format("gaussian_blur.y{}", k), {3, 1, k, 1}, per_channel);
  Tensor h = conv2d(x, kx, Tensor(), {1, 1, 0, radius, 1, 1, 3});
  return conv2d(h, ky, Tensor(), {1, 1, radius, 0, 1, 1, 3});
}

Tensor render_compare_loss(const RenderTensors& r, Tensor window, double blur_px) {
  if (!r.rgb.valid() || !r.mask.valid() || !window.valid()) fail("render_compare_loss: missing rendering or window");
  const Shape s = r.rgb.shape();
  if (window.shape() != s)
    fail("render_compare_loss: window '{}' {} must have the rendering's shape {}", window.name(),
         shape_str(window.shape()), shape_str(s));
  Tensor background = expand(mean(window, {2, 3}, true), s);
  Tensor uncovered = scale(expand(r.mask, s), -1.0f, 1.0f);
  Tensor gain = div(sum(mul(r.rgb, window), {2, 3}, true), scale(sum(mul(r.rgb, r.rgb), {2, 3}, true), 1.0f, 1e-6f));
  Tensor composite = add(mul(expand(gain, s), r.rgb), mul(uncovered, background));
  Tensor diff = sub(gaussian_blur(composite, blur_px), gaussian_blur(window, blur_px));
  return mean(mul(diff, diff));
}

Tensor render_depth_loss(const RenderTensors& r, Tensor observed, double scale_mm) {
  if (!r.depth.valid() || !r.coverage.valid() || !observed.valid())
    fail("render_depth_loss: missing rendering or observed depth");
  const Shape s = r.depth.shape();
  if (observed.shape() != Shape{s[0], 2, s[2], s[3]})
    fail("render_depth_loss: observed '{}' {} must be [B, 2, H, W] (depth, indicator) of the rendering's {}",
         observed.name(), shape_str(observed.shape()), shape_str(s));
  if (!(scale_mm > 0)) fail("render_depth_loss: scale {} mm must be positive", scale_mm);
  Tensor depth = slice(observed, 1, 0, 1), valid = slice(observed, 1, 1, 2);
  Tensor weight = mul(r.coverage, valid);  // no gradient: which pixels count
  Tensor observed_mm = div(depth, scale(valid, 1.0f, 1e-6f));
  Tensor x = scale(sub(r.depth, observed_mm), float(1.0 / scale_mm));
  Tensor x2 = mul(x, x);
  Tensor rho = div(x2, scale(x2, 1.0f, 1.0f));
  return mean_over_count(sum(mul(weight, rho)), sum(weight));
}

Tensor mean_over_count(Tensor sum, Tensor count) {
  return div(sum, scale(relu(scale(count, 1.0f, -1.0f)), 1.0f, 1.0f));  // max(count, 1) = relu(count - 1) + 1
}

}  // namespace vkp
