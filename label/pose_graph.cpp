// Pose-graph optimization with Ceres (pose_graph.h).
#include "label/pose_graph.h"

#include "label/pose_residuals.h"
#include "runtime/error.h"

namespace vkp::label {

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
    problem.AddResidualBlock(RelativePoseResidual::create(e.from_T_to, e.sigma_m, e.sigma_deg), loss,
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
