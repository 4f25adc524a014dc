#include "data/rotation_check.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <cstdio>

#include "runtime/error.h"

namespace vkp::data {

RotationChecker::~RotationChecker() {
  if (repaired_ == 0) return;
  fmt::print(stderr,
             "vkpose: {}: {} rotation(s) were up to {:.2g} from orthonormal and were replaced by the nearest "
             "rotation\n",
             file_, repaired_, worst_);
}

Eigen::Matrix3d RotationChecker::check(const Eigen::Matrix3d& R, const std::string& where) {
  if (!R.allFinite()) fail("{}: {}: the rotation has non-finite entries", file_, where);
  const double deviation = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (deviation <= kExact && det > 0) return R;
  if (deviation > kRepair || !(det > 0))
    fail(
        "{}: {}: not a rotation (R^T R differs from I by up to {:.3g}, det {:.3g}; a rotation within {:g} is "
        "re-orthonormalized)",
        file_, where, deviation, det, kRepair);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  ++repaired_;
  worst_ = std::max(worst_, deviation);
  return svd.matrixU() * svd.matrixV().transpose();
}

}  // namespace vkp::data
