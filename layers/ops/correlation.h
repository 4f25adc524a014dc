#pragma once
// Correlation cost volume (FlowNetC / PWC-Net): for every pixel of one feature map, the channel-mean product with
// the pixels of a second map within a square displacement window.
#include <cstdint>

#include "runtime/tensor.h"

namespace vkp {

// a, b [N, C, H, W] (same shape), d = max_displacement >= 0 -> [N, (2d + 1)^2, H, W]:
//   out[n, k, y, x] = (1 / C) * sum_c a[n, c, y, x] * b[n, c, y + dy, x + dx],   dy, dx in [-d, d],
// with channel k = (dy + d) * (2d + 1) + (dx + d): displacements row-major, dy the slow one, k = (2d + 1)^2 / 2
// the zero displacement. Pixels of b outside the image count as 0 (zero padding).
// Both a and b get gradients (both are learned features); each backward is a deterministic gather (one
// invocation per input element sums the outputs that read it, no atomics).
Tensor correlation(Tensor a, Tensor b, int64_t max_displacement);

}  // namespace vkp
