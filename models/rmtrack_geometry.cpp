#include "models/rmtrack_geometry.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "runtime/error.h"

namespace vkp::rmtrack {

Eigen::Matrix3d rotation_from_vector(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
}

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R) {
  Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

Label relative_pose_label(const Pose& src, const Pose& tgt) {
  if (!(src.t_m.z() > 0))
    fail("rmtrack: relative_pose_label needs a source pose in front of the camera (tz {})", src.t_m.z());
  Eigen::Vector3d r = rotation_vector(tgt.R * src.R.transpose());
  Eigen::Vector3d dt = (tgt.t_m - src.t_m) / src.t_m.z();
  return {r.x(), r.y(), r.z(), dt.x(), dt.y(), dt.z()};
}

Pose apply_pose_label(const Pose& src, const Label& label) {
  Pose out;
  out.R = rotation_from_vector({label[0], label[1], label[2]}) * src.R;
  out.t_m = src.t_m + src.t_m.z() * Eigen::Vector3d(label[3], label[4], label[5]);
  return out;
}

ViewFieldWindow view_field_crop(const Eigen::Vector3d& t, const Eigen::Matrix3d& K, double diameter_m,
                                double crop_scale) {
  if (!(t.z() > 0)) fail("rmtrack: crop window for an object at tz = {} m (behind the camera)", t.z());
  if (!(diameter_m > 0) || !(crop_scale > 0))
    fail("rmtrack: crop window needs a positive diameter ({} m) and crop scale ({})", diameter_m, crop_scale);
  const double fx = K(0, 0), fy = K(1, 1), tz2 = t.z() * t.z();
  const double centre_x = fx * t.x() / t.z() + K(0, 2), centre_y = fy * t.y() / t.z() + K(1, 2);  // eqs. 5-6
  const double distance = t.norm();
  ViewFieldWindow w;
  w.width = crop_scale * fx * diameter_m / distance * (t.x() * t.x() + tz2) / tz2;   // eq. 7
  w.height = crop_scale * fy * diameter_m / distance * (t.y() * t.y() + tz2) / tz2;  // eq. 8
  // The window [x0 - 0.5, x0 - 0.5 + width) is centred on the projection.
  w.x0 = centre_x + 0.5 - 0.5 * w.width;
  w.y0 = centre_y + 0.5 - 0.5 * w.height;
  return w;
}

std::array<double, 4> crop_intrinsics(const Eigen::Matrix3d& K, const ViewFieldWindow& w, int side) {
  const double sx = side / w.width, sy = side / w.height;
  return {K(0, 0) * sx, K(1, 1) * sy, (K(0, 2) - w.x0 + 0.5) * sx - 0.5, (K(1, 2) - w.y0 + 0.5) * sy - 0.5};
}

Pose perturb_pose(const Pose& gt, const Perturbation& p, Rng& rng) {
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const double ax = rng.normal() * p.rotation_deg * kDeg, ay = rng.normal() * p.rotation_deg * kDeg,
               az = rng.normal() * p.rotation_deg * kDeg;
  const Eigen::Matrix3d noise =
      (Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  Pose out;
  out.R = noise * gt.R;
  const double dx = rng.normal() * p.xy_m, dy = rng.normal() * p.xy_m, dz = rng.normal() * p.z_m;
  out.t_m = gt.t_m + Eigen::Vector3d(dx, dy, dz);
  out.t_m.z() = std::max(out.t_m.z(), p.min_z_fraction * gt.t_m.z());
  return out;
}

Pose closest_symmetric_pose(const Pose& gt, const Pose& source, const Symmetries& symmetries) {
  if (symmetries.empty()) return gt;
  std::vector<Pose> discrete{Pose{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()}};
  discrete.insert(discrete.end(), symmetries.discrete.begin(), symmetries.discrete.end());
  Pose best = gt;
  double best_trace = -4;
  for (const Pose& T : discrete) {
    Pose candidate{gt.R * T.R, gt.R * T.t_m + gt.t_m};
    if (!symmetries.continuous.empty()) {
      const Symmetries::Continuous& c = symmetries.continuous.front();
      const Eigen::Vector3d a = c.axis.normalized();
      const Eigen::Matrix3d M = source.R.transpose() * candidate.R;
      Eigen::Matrix3d ax;
      ax << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
      const double A = M.trace() - a.dot(M * a), B = (M * ax).trace();
      const Eigen::Matrix3d Ra = Eigen::AngleAxisd(std::atan2(B, A), a).toRotationMatrix();
      // The rotation about the axis through the offset point o: p -> Ra (p - o) + o.
      candidate.t_m += candidate.R * (c.offset_m - Ra * c.offset_m);
      candidate.R = candidate.R * Ra;
    }
    const double trace = (source.R.transpose() * candidate.R).trace();
    if (trace > best_trace) best_trace = trace, best = candidate;
  }
  return best;
}

}  // namespace vkp::rmtrack
