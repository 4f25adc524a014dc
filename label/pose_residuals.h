#pragma once
// Ceres pieces shared by the pose graph and the bundle adjustment: a frame pose as 6 parameters (axis-angle
// rotation, then translation, of world_from_frame) and the relative-pose residual. Includes Ceres: only for
// label/*.cpp.
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Cholesky>
#include <array>

#include "label/geometry.h"
#include "runtime/error.h"

namespace vkp::label {

using PoseParameters = std::array<double, 6>;

inline PoseParameters to_parameters(const Eigen::Isometry3d& pose) {
  const Eigen::AngleAxisd aa(pose.linear());
  const Eigen::Vector3d w = aa.angle() * aa.axis();
  return {w.x(), w.y(), w.z(), pose.translation().x(), pose.translation().y(), pose.translation().z()};
}

inline Eigen::Isometry3d from_parameters(const PoseParameters& p) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d w(p[0], p[1], p[2]);
  if (w.norm() > 0) pose.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  pose.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return pose;
}

// r = S log(measured^-1 * (world_from_a^-1 * world_from_b)): the rotation part (axis-angle, radians), then the
// translation part (metres), both in frame b, whitened by an upper-triangular square root S of the edge's
// information (S^T S = information).
struct RelativePoseResidual {
  Eigen::Matrix3d measured_R;
  Eigen::Vector3d measured_t;
  Matrix6d sqrt_information;

  RelativePoseResidual(const Eigen::Isometry3d& a_T_b, const Matrix6d& information)
      : measured_R(a_T_b.linear()), measured_t(a_T_b.translation()) {
    const Eigen::LLT<Matrix6d> llt(information);
    if (llt.info() != Eigen::Success) fail("RelativePoseResidual: the edge's information is not positive definite");
    sqrt_information = llt.matrixU();
  }

  template <typename T>
  bool operator()(const T* pose_a, const T* pose_b, T* residual) const {
    using Mat3 = Eigen::Matrix<T, 3, 3>;
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    Mat3 Ra, Rb;
    ceres::AngleAxisToRotationMatrix(pose_a, ceres::ColumnMajorAdapter3x3(Ra.data()));
    ceres::AngleAxisToRotationMatrix(pose_b, ceres::ColumnMajorAdapter3x3(Rb.data()));
    const Vec3 ta(pose_a[3], pose_a[4], pose_a[5]), tb(pose_b[3], pose_b[4], pose_b[5]);
    const Mat3 R_ab = Ra.transpose() * Rb;
    const Vec3 t_ab = Ra.transpose() * (tb - ta);
    const Mat3 mR = measured_R.cast<T>();
    const Mat3 R_err = mR.transpose() * R_ab;
    Eigen::Matrix<T, 6, 1> e;
    e.template tail<3>() = mR.transpose() * (t_ab - measured_t.cast<T>());
    T w[3];
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R_err.data()), w);
    for (int i = 0; i < 3; ++i) e[i] = w[i];
    Eigen::Map<Eigen::Matrix<T, 6, 1>> r(residual);
    r = sqrt_information.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Isometry3d& a_T_b, const Matrix6d& information) {
    return new ceres::AutoDiffCostFunction<RelativePoseResidual, 6, 6, 6>(new RelativePoseResidual(a_T_b, information));
  }
};

}  // namespace vkp::label
