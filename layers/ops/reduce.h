#pragma once
// Reductions over axes.
#include <vector>

#include "runtime/tensor.h"

namespace vkp {

// Sum / mean over `axes` (negative allowed; empty = all axes). keepdim keeps reduced axes as size 1.
Tensor sum(Tensor x, std::vector<int> axes = {}, bool keepdim = false);
Tensor mean(Tensor x, std::vector<int> axes = {}, bool keepdim = false);
// Sums `x` down to `shape`, which must broadcast to x's shape (the backward of broadcasting).
Tensor sum_to(Tensor x, const Shape& shape);

}  // namespace vkp
