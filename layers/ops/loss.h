#pragma once
// Regression losses: the mean over all elements of a pointwise loss of pred - target, as a scalar [1].
// pred and target must have the same shape; both receive gradients when they require them.
#include "runtime/tensor.h"

namespace vkp {

Tensor mse_loss(Tensor pred, Tensor target);
Tensor l1_loss(Tensor pred, Tensor target);
// 0.5 d^2 / beta where |d| < beta, else |d| - 0.5 beta (PyTorch's form; beta = 0 is the L1 loss).
Tensor smooth_l1_loss(Tensor pred, Tensor target, float beta = 1.0f);

}  // namespace vkp
