#pragma once
// Elementary functions the activation set lacks, with their gradients: the square root (vector norms in the 6-D
// rotation's Gram-Schmidt and the Euclidean translation loss) and the arc cosine (the geodesic rotation loss).
#include "runtime/tensor.h"

namespace vkp {

// sqrt(x + eps), elementwise; eps keeps the gradient 1 / (2 sqrt(x + eps)) finite at x = 0. Inputs below -eps
// give 0 with zero gradient.
Tensor sqrt_eps(Tensor x, float eps = 1e-12f);
// acos(clamp(x, -1 + eps, 1 - eps)), elementwise (the geodesic loss, docs/formulas.md); the gradient
// -1 / sqrt(1 - x^2) inside the clamp and 0 outside, so it stays finite at identical rotations.
Tensor acos_clamped(Tensor x, float eps = 1e-6f);

}  // namespace vkp
