#pragma once
// Pooling and resizing over NCHW inputs, as torch.nn.functional defines them. Every backward is a gather (each
// input position sums the outputs that read it, in a fixed order): deterministic, no atomics.
#include <cstdint>

#include "runtime/tensor.h"

namespace vkp {

// A (height, width) pair; one integer means both.
struct Pair2d {
  int64_t h, w;
  constexpr Pair2d(int64_t both) : h(both), w(both) {}  // implicit, so that max_pool2d(x, 3, 2) reads as in PyTorch
  constexpr Pair2d(int64_t h_, int64_t w_) : h(h_), w(w_) {}
};

// Max over each window; padding counts as -inf and must be at most half the kernel (as PyTorch checks). The backward
// sends each output's gradient to its argmax (the first maximum of the window in row-major order, as PyTorch), which
// the forward saves as an i32 temporary.
Tensor max_pool2d(Tensor x, Pair2d kernel, Pair2d stride, Pair2d padding = 0, Pair2d dilation = 1,
                  bool ceil_mode = false);

// Mean over each window; padding (at most half the window) counts as zeros in the divisor when count_include_pad,
// and a ceil_mode window that runs past the padding is clipped there, as PyTorch does.
Tensor avg_pool2d(Tensor x, Pair2d kernel, Pair2d stride, Pair2d padding = 0, bool count_include_pad = true,
                  bool ceil_mode = false);

// Mean over the windows [floor(i H / out), ceil((i + 1) H / out)) of each axis (nn.AdaptiveAvgPool2d).
Tensor adaptive_avg_pool2d(Tensor x, int64_t out_h, int64_t out_w);

// Mean over H and W: [N, C], or [N, C, 1, 1] with keepdim.
Tensor global_avg_pool(Tensor x, bool keepdim = false);

// interpolate(x, size = (out_h, out_w), mode = 'bilinear', align_corners): with align_corners the corner pixels
// map onto each other; without, pixel centers do (half-pixel offsets, negative source coordinates clamped to 0).
Tensor resize_bilinear(Tensor x, int64_t out_h, int64_t out_w, bool align_corners);

}  // namespace vkp
