#pragma once
// Convolutions over NCHW tensors with PyTorch's semantics and weight layout: conv2d (bias and activation fused
// into the kernel's epilogue) and conv1d (conv2d over a height of 1).
#include "layers/ops/eltwise.h"
#include "runtime/tensor.h"

namespace vkp {

struct Conv2dOptions {
  int stride_h = 1, stride_w = 1, pad_h = 0, pad_w = 0, dilation_h = 1, dilation_w = 1, groups = 1;

  // The same stride, padding and dilation along both axes.
  static Conv2dOptions square(int stride, int padding = 0, int dilation = 1, int groups = 1) {
    return {stride, stride, padding, padding, dilation, dilation, groups};
  }
};

// y = act(conv(x, weight) + bias + residual): x [N, C, H, W], weight [O, C / groups, KH, KW], bias [O] or an
// invalid Tensor(); y [N, O, OH, OW] with OH = (H + 2 pad_h - dilation_h (KH - 1) - 1) / stride_h + 1 (likewise
// OW); residual (a residual block's skip connection) of y's shape or an invalid Tensor(). GELU runs as a separate
// elementwise op; the other activations are fused (their derivative follows from y). The residual rides in the
// epilogue of 1x1 convolutions (GEMMs); the others add it as an elementwise op.
Tensor conv2d(Tensor x, Tensor weight, Tensor bias, Conv2dOptions o = {}, Activation act = Activation::None,
              Tensor residual = Tensor());

// x [N, C, L], weight [O, C / groups, K], bias [O] or invalid; y [N, O, L_out].
Tensor conv1d(Tensor x, Tensor weight, Tensor bias, int stride = 1, int padding = 0, int dilation = 1, int groups = 1);

}  // namespace vkp
