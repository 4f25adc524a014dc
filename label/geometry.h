#pragma once
// Shared vocabulary of the automatic labeler (label/): pinhole intrinsics and rigid transforms in METRES.
// Camera frames are OpenCV's (x right, y down, z forward). A pose named a_from_b maps points of frame b into
// frame a: p_a = a_from_b * p_b. The world is the first frame's camera.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace vkp::label {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Eigen::Vector3d back_project(double u_px, double v_px, double z_m) const {
    return {(u_px - cx) / fx * z_m, (v_px - cy) / fy * z_m, z_m};
  }
  Eigen::Vector2d project(const Eigen::Vector3d& p) const { return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy}; }
};

// The cross-product matrix: skew(v) * x = v x x.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Angle of the rotation of `pose`, degrees.
inline double rotation_angle_deg(const Eigen::Isometry3d& pose) {
  const double c = std::clamp((pose.linear().trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / 3.14159265358979323846;
}

}  // namespace vkp::label
