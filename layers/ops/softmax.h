#pragma once
// Softmax and log-softmax over the last axis.
#include "runtime/tensor.h"

namespace vkp {

// Numerically stable: each row's max is subtracted before exponentiating. A row of length 1 gives 1 (log: 0).
Tensor softmax(Tensor x);
Tensor log_softmax(Tensor x);

}  // namespace vkp
