#pragma once
// nn.Linear: weight [out, in], bias [out], PyTorch's default initialization U(-1/sqrt(in), 1/sqrt(in)).
#include <string>

#include "layers/ops/eltwise.h"
#include "runtime/graph.h"

namespace vkp {

class Linear {
 public:
  Linear(Graph& g, const std::string& name, int64_t in_features, int64_t out_features, bool bias = true);
  // act(x W^T + b), bias and activation fused into the GEMM.
  Tensor operator()(Tensor x, Activation act = Activation::None) const;

  Tensor weight, bias;
};

}  // namespace vkp
