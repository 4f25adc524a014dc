#pragma once
// Pose quantities as graph ops, built from primitives (elementwise, reductions, layers/ops/elementary.h), so their
// gradients come for free: PoET's 6-D rotation (Zhou et al. 2019, docs/formulas.md), the geodesic angle between
// rotations and the Euclidean distance between translations, the two losses PoET and STPose sum over decoder
// layers.
#include "runtime/tensor.h"

namespace vkp {

// r6 [..., 6] = (a1, a2) -> R [..., 3, 3] (row, column): x = normalize(a1), z = normalize(x cross a2),
// y = z cross x, R = [x y z] as columns (the CPU form is rotation_from_6d in trainers/bop_pose/poselectr.h).
// `eps` under the square roots keeps a zero a1 or a1 parallel to a2 finite.
Tensor rotation_matrix_from_6d(Tensor r6, float eps = 1e-12f);
// The rotation angle of R_a^T R_b, both [..., 3, 3] -> [...]: acos(clamp((trace(R_a^T R_b) - 1) / 2)) in radians.
Tensor geodesic_angle(Tensor r_a, Tensor r_b, float eps = 1e-6f);
// |a - b| over the last axis: [..., D] -> [...].
Tensor euclidean_distance(Tensor a, Tensor b, float eps = 1e-12f);

}  // namespace vkp
