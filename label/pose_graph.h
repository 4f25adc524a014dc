#pragma once
// Pose graph over the frames of a sequence: odometry edges between consecutive frames and loop-closure edges
// between distant ones, each a measured relative pose; optimized with Ceres under a robust loss, the first frame
// held fixed (it carries the given labels). Ceres stays inside the .cpp files.
#include <optional>
#include <vector>

#include "label/geometry.h"

namespace vkp::label {

struct PoseEdge {
  int from = 0, to = 0;
  Eigen::Isometry3d from_T_to = Eigen::Isometry3d::Identity();  // measured pose of frame `to` in frame `from`
  bool loop_closure = false;
  // Measurement noise (the residual is divided by these): about what ICP reaches on RGB-D depth noise. Only the
  // ratio between edges matters to the pose graph; against the reprojection errors of the bundle adjustment, the
  // absolute value does.
  double sigma_m = 0.0003, sigma_deg = 0.03;
  // The full information of the residual (rotation in radians, then translation in metres, both in frame `to`),
  // e.g. from ICP's Gauss-Newton Hessian (edge_information_from_icp); when set it replaces the sigmas.
  std::optional<Matrix6d> information;
};

// The edge's information: `information` when set, else diag(1/sigma_rad^2 x3, 1/sigma_m^2 x3).
Matrix6d information_of(const PoseEdge& edge);

// ICP's information of a left perturbation of target_from_source (T' = exp(d) T, IcpResult::information) as the
// information of an edge measuring target_from_source (a right perturbation, T' = T exp(d'), d' = Ad(T^-1) d),
// rescaled to the determinant of the isotropic sigmas: ICP's Hessian says which directions the depth pins and
// which it leaves to the features (its shape), but treats neighbouring depth pixels as independent and so is
// far too confident (its scale).
Matrix6d edge_information_from_icp(const Matrix6d& icp_information, const Eigen::Isometry3d& target_from_source,
                                   double sigma_m, double sigma_deg);

struct PoseGraphOptions {
  // Cauchy loss scale on the whitened residual: a wrong loop closure (several sigmas off) loses its pull.
  double robust_scale = 3.0;
  int max_iterations = 100;
};
struct PoseGraphReport {
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;
};

// world_from_frame: the initial poses (e.g. chained odometry), optimized in place; frame 0 stays fixed.
PoseGraphReport optimize_pose_graph(std::vector<Eigen::Isometry3d>& world_from_frame,
                                    const std::vector<PoseEdge>& edges, const PoseGraphOptions& options = {});

// The poses of chaining the odometry edges (i-1 -> i) from frame 0 at the identity.
std::vector<Eigen::Isometry3d> chain_odometry(const std::vector<PoseEdge>& edges, int frame_count);

}  // namespace vkp::label
