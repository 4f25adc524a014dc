// Pose-graph optimization with Ceres (pose_graph.h).
#include "label/pose_graph.h"

#include <Eigen/Cholesky>
#include <cmath>

#include "label/pose_residuals.h"
#include "runtime/error.h"

namespace vkp::label {

namespace {

Matrix6d isotropic_information(double sigma_m, double sigma_deg) {
  const double sigma_rad = sigma_deg * 3.14159265358979323846 / 180.0;
  Matrix6d information = Matrix6d::Zero();
  information.diagonal() << Eigen::Vector3d::Constant(1.0 / (sigma_rad * sigma_rad)),
      Eigen::Vector3d::Constant(1.0 / (sigma_m * sigma_m));
  return information;
}

}  // namespace

Matrix6d information_of(const PoseEdge& edge) {
  return edge.information ? *edge.information : isotropic_information(edge.sigma_m, edge.sigma_deg);
}

Matrix6d edge_information_from_icp(const Matrix6d& icp_information, const Eigen::Isometry3d& target_from_source,
                                   double sigma_m, double sigma_deg) {
  // d = A^-1 d' with A^-1 = [[R, 0], [[t]x R, R]] (rotation first): exp(d) T = T exp(d').
  const Eigen::Matrix3d R = target_from_source.linear();
  Matrix6d A_inv = Matrix6d::Zero();
  A_inv.topLeftCorner<3, 3>() = R;
  A_inv.bottomLeftCorner<3, 3>() = skew(target_from_source.translation()) * R;
  A_inv.bottomRightCorner<3, 3>() = R;
  Matrix6d information = A_inv.transpose() * icp_information * A_inv;
  information = 0.5 * (information + information.transpose());
  const Eigen::LDLT<Matrix6d> ldlt(information);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0))
    fail("edge_information_from_icp: the ICP information is not positive definite");
  const double log_det = ldlt.vectorD().array().log().sum();
  const double reference_log_det =
      isotropic_information(sigma_m, sigma_deg).diagonal().array().log().sum();
  return information * std::exp((reference_log_det - log_det) / 6.0);
}

std::vector<Eigen::Isometry3d> chain_odometry(const std::vector<PoseEdge>& edges, int frame_count) {
  std::vector<Eigen::Isometry3d> poses(size_t(frame_count), Eigen::Isometry3d::Identity());
  std::vector<bool> have(size_t(frame_count), false);
  if (frame_count > 0) have[0] = true;
  for (const PoseEdge& e : edges) {
    if (e.loop_closure || e.to != e.from + 1 || e.to >= frame_count) continue;
    if (!have[size_t(e.from)]) fail("chain_odometry: frame {} has no pose before edge {} -> {}", e.from, e.from, e.to);
    poses[size_t(e.to)] = poses[size_t(e.from)] * e.from_T_to;
    have[size_t(e.to)] = true;
  }
  for (int i = 0; i < frame_count; ++i)
    if (!have[size_t(i)]) fail("chain_odometry: no odometry edge reaches frame {}", i);
  return poses;
}

PoseGraphReport optimize_pose_graph(std::vector<Eigen::Isometry3d>& world_from_frame,
                                    const std::vector<PoseEdge>& edges, const PoseGraphOptions& options) {
  std::vector<PoseParameters> params;
  for (const Eigen::Isometry3d& pose : world_from_frame) params.push_back(to_parameters(pose));
  ceres::Problem problem;
  for (const PoseEdge& e : edges) {
    if (e.from < 0 || e.to < 0 || size_t(e.from) >= params.size() || size_t(e.to) >= params.size())
      fail("optimize_pose_graph: edge {} -> {} outside the {} frames", e.from, e.to, params.size());
    ceres::LossFunction* loss = e.loop_closure ? new ceres::CauchyLoss(options.robust_scale) : nullptr;
    problem.AddResidualBlock(RelativePoseResidual::create(e.from_T_to, information_of(e)), loss,
                             params[size_t(e.from)].data(), params[size_t(e.to)].data());
  }
  PoseGraphReport report;
  if (params.empty() || !problem.HasParameterBlock(params[0].data())) return report;
  problem.SetParameterBlockConstant(params[0].data());
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = 2;
  solver.function_tolerance = 1e-10;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.iterations = int(summary.iterations.size());
  for (size_t i = 0; i < params.size(); ++i) world_from_frame[i] = from_parameters(params[i]);
  return report;
}

}  // namespace vkp::label
