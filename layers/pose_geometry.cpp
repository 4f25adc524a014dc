#include "layers/pose_geometry.h"

#include "layers/ops/elementary.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

namespace {

Tensor normalize_last(Tensor v, float eps) {
  return div(v, sqrt_eps(sum(mul(v, v), {-1}, true), eps));
}

// a cross b over the last axis of size 3.
Tensor cross3(Tensor a, Tensor b) {
  auto c = [](Tensor t, int i) { return slice(t, -1, i, i + 1); };
  return concat({sub(mul(c(a, 1), c(b, 2)), mul(c(a, 2), c(b, 1))),
                 sub(mul(c(a, 2), c(b, 0)), mul(c(a, 0), c(b, 2))),
                 sub(mul(c(a, 0), c(b, 1)), mul(c(a, 1), c(b, 0)))},
                -1);
}

Shape with_last(Shape s, std::initializer_list<int64_t> last) {
  s.pop_back();
  s.insert(s.end(), last);
  return s;
}

}  // namespace

Tensor rotation_matrix_from_6d(Tensor r6, float eps) {
  if (!r6.valid() || r6.rank() < 1 || r6.dim(r6.rank() - 1) != 6)
    fail("rotation_matrix_from_6d: input must be [..., 6], is {}",
         r6.valid() ? shape_str(r6.shape()) : std::string("invalid"));
  Tensor x = normalize_last(slice(r6, -1, 0, 3), eps);
  Tensor z = normalize_last(cross3(x, slice(r6, -1, 3, 6)), eps);
  Tensor y = cross3(z, x);
  const Shape column = with_last(r6.shape(), {3, 1});
  return concat({reshape(x, column), reshape(y, column), reshape(z, column)}, -1);
}

Tensor geodesic_angle(Tensor r_a, Tensor r_b, float eps) {
  if (!r_a.valid() || !r_b.valid() || r_a.shape() != r_b.shape() || r_a.rank() < 2 ||
      r_a.dim(r_a.rank() - 1) != 3 || r_a.dim(r_a.rank() - 2) != 3)
    fail("geodesic_angle: rotations must both be [..., 3, 3], are {} and {}",
         r_a.valid() ? shape_str(r_a.shape()) : "invalid", r_b.valid() ? shape_str(r_b.shape()) : "invalid");
  // trace(R_a^T R_b) = sum of the elementwise product.
  Tensor trace = sum(mul(r_a, r_b), {-2, -1});
  return acos_clamped(scale(trace, 0.5f, -0.5f), eps);
}

Tensor euclidean_distance(Tensor a, Tensor b, float eps) {
  if (!a.valid() || !b.valid() || a.shape() != b.shape())
    fail("euclidean_distance: operands must have one shape, are {} and {}",
         a.valid() ? shape_str(a.shape()) : "invalid", b.valid() ? shape_str(b.shape()) : "invalid");
  Tensor d = sub(a, b);
  return sqrt_eps(sum(mul(d, d), {-1}), eps);
}

}  // namespace vkp
