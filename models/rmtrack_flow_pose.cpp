#include "models/rmtrack_flow_pose.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "models/rmtrack_loss.h"
#include "runtime/error.h"

namespace vkp::rmtrack {

FlowPoseResult pose_from_flow(const Pose& source, const std::array<double, 4>& k, const std::vector<float>& flow,
                              const std::vector<float>& xyz, const std::vector<float>& mask, int S,
                              const FlowPoseOptions& o) {
  if (S < 8 || S % 8 != 0) fail("rmtrack flow pose: crop side {} must be a positive multiple of 8", S);
  const size_t s = size_t(S / 8), plane = size_t(S) * size_t(S);
  if (flow.size() != 2 * s * s || xyz.size() != 3 * plane || mask.size() != plane)
    fail("rmtrack flow pose: flow {} / xyz {} / mask {} values for a {} x {} crop", flow.size(), xyz.size(),
         mask.size(), S, S);
  std::vector<cv::Point3d> model;
  std::vector<cv::Point2d> image;
  for (size_t py = 0; py < s; ++py)
    for (size_t px = 0; px < s; ++px) {
      double point[3] = {0, 0, 0}, pixel[2] = {0, 0}, count = 0;
      for (size_t y = 8 * py; y < 8 * py + 8; ++y)
        for (size_t x = 8 * px; x < 8 * px + 8; ++x) {
          const size_t p = y * size_t(S) + x;
          if (mask[p] <= 0.5f) continue;
          for (size_t a = 0; a < 3; ++a) point[a] += 1e-3 * xyz[a * plane + p];  // metres
          pixel[0] += double(x), pixel[1] += double(y), count += 1;
        }
      if (count < o.min_patch_coverage * 64) continue;
      const size_t cell = py * s + px;
      model.emplace_back(point[0] / count, point[1] / count, point[2] / count);
      image.emplace_back(pixel[0] / count + kFlowScale * flow[cell], pixel[1] / count + kFlowScale * flow[s * s + cell]);
    }
  FlowPoseResult r;
  r.pose = source;
  r.patches = int(model.size());
  if (r.patches < std::max(o.min_patches, 4)) return r;
  const cv::Matx33d K(k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1);
  cv::Matx33d R;
  cv::eigen2cv(source.R, R);
  cv::Vec3d rvec, tvec(source.t_m.x(), source.t_m.y(), source.t_m.z());
  cv::Rodrigues(R, rvec);
  if (!cv::solvePnP(model, image, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE)) return r;
  cv::Rodrigues(rvec, R);
  if (!(tvec[2] > 0) || !std::isfinite(tvec[0] + tvec[1] + tvec[2])) return r;
  cv::cv2eigen(R, r.pose.R);
  r.pose.t_m = Eigen::Vector3d(tvec[0], tvec[1], tvec[2]);
  r.solved = true;
  return r;
}

const char* pose_solver_name(PoseSolver solver) {
  switch (solver) {
    case PoseSolver::Regression: return "regression";
    case PoseSolver::Flow: return "flow";
    case PoseSolver::FlowPnp: return "flow-pnp";
  }
  return "?";
}

Pose solved_pose(PoseSolver solver, const Pose& regressed, const FlowPoseResult& fit) {
  if (solver == PoseSolver::Regression || !fit.solved) return regressed;
  if (solver == PoseSolver::FlowPnp) return fit.pose;
  return Pose{fit.pose.R, fit.pose.t_m * (regressed.t_m.z() / fit.pose.t_m.z())};
}

}  // namespace vkp::rmtrack
