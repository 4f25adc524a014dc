#pragma once
// Feature matching between two frames and the RANSAC rigid fit on the 3-D/3-D correspondences (Kabsch/Umeyama
// without scale). Marker corners match by id; SIFT keypoints by Lowe's ratio test, kept only when mutual.
#include <cstdint>
#include <vector>

#include "label/features.h"

namespace vkp::label {

struct Match {
  int a = 0, b = 0;  // feature indices in frame a and frame b
};
std::vector<Match> match_features(const FrameFeatures& a, const FrameFeatures& b, double ratio = 0.8);

// The least-squares rigid transform with dst ~ T * src (at least 3 non-collinear pairs).
Eigen::Isometry3d fit_rigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst);

struct RansacOptions {
  int iterations = 500;
  double inlier_distance_m = 0.01;
  int min_inliers = 12;
  uint64_t seed = 0;
};
struct RigidFit {
  bool ok = false;  // at least min_inliers inliers
  Eigen::Isometry3d dst_from_src = Eigen::Isometry3d::Identity();
  std::vector<int> inliers;  // indices into src/dst
  double rms_m = 0;          // over the inliers
};
// Minimal 3-point samples, the transform with the most inliers refitted on all of them (twice, so the inlier set
// matches the refitted transform).
RigidFit ransac_rigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                      const RansacOptions& options = {});

// match_features + ransac_rigid between two frames; fit.dst_from_src is a_from_b (frame b into frame a).
struct FrameMatch {
  RigidFit fit;                // dst = frame a, src = frame b
  std::vector<Match> inliers;  // the matches behind the fit's inliers
  int candidates = 0;          // matches before RANSAC
};
FrameMatch match_frames(const FrameFeatures& a, const FrameFeatures& b, const RansacOptions& options = {},
                        double ratio = 0.8);

}  // namespace vkp::label
