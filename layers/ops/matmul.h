#pragma once
// Matrix products (GEMM) and the fully connected layer with its bias and activation fused into the GEMM.
#include "layers/ops/eltwise.h"
#include "runtime/tensor.h"

namespace vkp {

// a [..., M, K] (or [..., K, M] when transpose_a) times b [..., K, N] (or [..., N, K] when transpose_b): the
// leading (batch) dimensions must be equal, or one operand is rank 2 and shared by every batch entry (weights).
Tensor matmul(Tensor a, Tensor b, bool transpose_a = false, bool transpose_b = false);

// y = act(x weight^T + bias + residual), PyTorch layout: x [..., in], weight [out, in], bias [out] or an invalid
// Tensor(), residual [..., out] (the skip connection of a residual block) or an invalid Tensor(). Bias, residual
// and activation run in the GEMM's epilogue, except GELU, which runs as a separate elementwise op.
Tensor linear(Tensor x, Tensor weight, Tensor bias, Activation act = Activation::None, Tensor residual = Tensor());

namespace ops {
// Where a GEMM's bias applies: one value per column (a linear layer's) or per row (a 1x1 convolution's, whose
// rows are output channels).
enum class BiasAlong { Columns, Rows };
// act(op(a) op(b) + bias + residual) as one GEMM dispatch, without an autograd record: for ops whose own
// backward rule is built of GEMMs (conv2d's 1x1 path). Shapes as matmul's; bias [N] or [M] by `along`, or
// Tensor(); residual of the product's shape, or Tensor().
Tensor gemm(const char* op, Tensor a, Tensor b, Tensor bias, bool transpose_a, bool transpose_b, Activation act,
            BiasAlong along = BiasAlong::Columns, Tensor residual = Tensor());
}  // namespace ops

}  // namespace vkp
