#pragma once
// Normalization over the last axis.
#include "runtime/tensor.h"

namespace vkp {

// (x - mean) / sqrt(var + eps) * gamma + beta over the last axis (biased variance, as PyTorch). gamma and beta
// have shape [C], C the last axis; either may be an invalid Tensor() for no scale or no shift.
Tensor layer_norm(Tensor x, Tensor gamma, Tensor beta, float eps = 1e-5f);

}  // namespace vkp
