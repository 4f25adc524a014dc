#pragma once
// nn.Linear: weight [out, in], bias [out], PyTorch's default initialization U(-1/sqrt(in), 1/sqrt(in)).
#include <string>

#include "layers/ops/eltwise.h"
#include "runtime/graph.h"

namespace vkp {

// act(x W^T + b) for a weight of any size. A weight whose bytes exceed `max_block_bytes` (0: the device's
// maxStorageBufferRange, 128 MiB on lavapipe) is used as row blocks that each fit one binding
// (Graph::parameter_rows), one GEMM a block, whose outputs are concatenated: VGG19's fc6 (4096 x 25088, 392 MiB)
// runs this way on lavapipe. Gradients land in the same parameter as they would unsplit.
// A residual ([..., out], or an invalid Tensor()) is added before the activation: in the GEMM's epilogue, or after
// the concatenation when the weight is split.
Tensor linear_in_row_blocks(Tensor x, Tensor weight, Tensor bias, Activation act = Activation::None,
                            uint64_t max_block_bytes = 0, Tensor residual = Tensor());

class Linear {
 public:
  Linear(Graph& g, const std::string& name, int64_t in_features, int64_t out_features, bool bias = true);
  // act(x W^T + b + residual), bias, residual and activation fused into the GEMM; in row blocks where W exceeds
  // max_block_bytes.
  Tensor operator()(Tensor x, Activation act = Activation::None, Tensor residual = Tensor()) const;

  Tensor weight, bias;
  uint64_t max_block_bytes = 0;  // 0: one storage binding of the device
};

}  // namespace vkp
