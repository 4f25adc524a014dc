// Bundle adjustment with Ceres (bundle_adjustment.h).
#include "label/bundle_adjustment.h"

#include <algorithm>
#include <cmath>

#include "label/pose_residuals.h"
#include "runtime/error.h"

namespace vkp::label {

namespace {

// Camera point of world point X seen from pose (world_from_frame): R^T (X - t).
template <typename T>
void to_camera(const T* pose, const T* X, T* p) {
  const T d[3] = {X[0] - pose[3], X[1] - pose[4], X[2] - pose[5]};
  const T minus_w[3] = {-pose[0], -pose[1], -pose[2]};
  ceres::AngleAxisRotatePoint(minus_w, d, p);
}

struct ReprojectionResidual {
  Intrinsics k;
  Eigen::Vector2d pixel;
  double inv_sigma_px;
  template <typename T>
  bool operator()(const T* pose, const T* X, T* residual) const {
    T p[3];
    to_camera(pose, X, p);
    if (p[2] <= T(1e-6)) return false;  // behind the camera: Ceres rejects the step
    residual[0] = (T(k.fx) * p[0] / p[2] + T(k.cx) - T(pixel.x())) * T(inv_sigma_px);
    residual[1] = (T(k.fy) * p[1] / p[2] + T(k.cy) - T(pixel.y())) * T(inv_sigma_px);
    return true;
  }
};

struct DepthResidual {
  double depth_m, inv_sigma_m;
  template <typename T>
  bool operator()(const T* pose, const T* X, T* residual) const {
    T p[3];
    to_camera(pose, X, p);
    residual[0] = (p[2] - T(depth_m)) * T(inv_sigma_m);
    return true;
  }
};

double observation_sigma_px(const Observation& o, const BundleOptions& options) {
  if (o.marker_corner) return options.marker_pixel_sigma;
  if (options.sift_reference_size_px <= 0) return options.pixel_sigma;
  return options.pixel_sigma * std::max(1.0, o.size_px / options.sift_reference_size_px);
}

}  // namespace

double rms_reprojection_px(const BundleProblem& problem) {
  double sum2 = 0;
  for (const Observation& o : problem.observations) {
    const Eigen::Vector3d p =
        problem.world_from_frame[size_t(o.frame)].inverse() * problem.points_world_m[size_t(o.point)];
    if (p.z() <= 0) return INFINITY;
    sum2 += (problem.k.project(p) - o.pixel).squaredNorm();
  }
  return problem.observations.empty() ? 0 : std::sqrt(sum2 / double(problem.observations.size()));
}

BundleReport bundle_adjust(BundleProblem& problem, const BundleOptions& options) {
  BundleReport report;
  report.observations = int(problem.observations.size());
  report.points = int(problem.points_world_m.size());
  report.rms_reprojection_before_px = rms_reprojection_px(problem);
  std::vector<PoseParameters> poses;
  for (const Eigen::Isometry3d& pose : problem.world_from_frame) poses.push_back(to_parameters(pose));
  std::vector<std::array<double, 3>> points;
  for (const Eigen::Vector3d& X : problem.points_world_m) points.push_back({X.x(), X.y(), X.z()});

  ceres::Problem ceres_problem;
  for (const Observation& o : problem.observations) {
    if (o.frame < 0 || size_t(o.frame) >= poses.size() || o.point < 0 || size_t(o.point) >= points.size())
      fail("bundle_adjust: observation of point {} in frame {} is out of range", o.point, o.frame);
    double* pose = poses[size_t(o.frame)].data();
    double* X = points[size_t(o.point)].data();
    ceres_problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionResidual, 2, 6, 3>(
                                       new ReprojectionResidual{problem.k, o.pixel, 1.0 / observation_sigma_px(o, options)}),
                                   new ceres::HuberLoss(options.huber_sigmas), pose, X);
    if (o.depth_m > 0)
      ceres_problem.AddResidualBlock(new ceres::AutoDiffCostFunction<DepthResidual, 1, 6, 3>(new DepthResidual{
                                         o.depth_m, 1.0 / (options.depth_sigma_fraction * o.depth_m)}),
                                     new ceres::HuberLoss(options.huber_sigmas), pose, X);
  }
  for (const PoseEdge& e : problem.pose_priors)
    ceres_problem.AddResidualBlock(
        RelativePoseResidual::create(e.from_T_to, information_of(e) * (options.prior_weight * options.prior_weight)),
        e.loop_closure ? new ceres::CauchyLoss(options.loop_robust_scale * options.prior_weight) : nullptr,
        poses[size_t(e.from)].data(),
        poses[size_t(e.to)].data());
  if (ceres_problem.NumResidualBlocks() == 0) {
    report.rms_reprojection_after_px = report.rms_reprojection_before_px;
    return report;
  }
  if (!poses.empty() && ceres_problem.HasParameterBlock(poses[0].data()))
    ceres_problem.SetParameterBlockConstant(poses[0].data());

  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_SCHUR;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = 2;
  solver.function_tolerance = 1e-10;  // as the pose graph: its solution is the start, small gains count
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &ceres_problem, &summary);
  report.iterations = int(summary.iterations.size());
  for (size_t i = 0; i < poses.size(); ++i) problem.world_from_frame[i] = from_parameters(poses[i]);
  for (size_t j = 0; j < points.size(); ++j)
    problem.points_world_m[j] = Eigen::Vector3d(points[j][0], points[j][1], points[j][2]);
  report.rms_reprojection_after_px = rms_reprojection_px(problem);
  return report;
}

}  // namespace vkp::label
