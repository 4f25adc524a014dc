#pragma once
// Point-to-plane ICP on the depth point clouds, coarse to fine: refines a frame-to-frame transform that the
// feature RANSAC gave (or identity / the previous motion when a frame has too few features).
#include <cstddef>  // data/image.h uses size_t without including it
#include <vector>

#include "data/image.h"
#include "label/geometry.h"

namespace vkp::label {

struct PointCloud {
  std::vector<Eigen::Vector3d> points_m, normals;  // camera frame; normals unit, facing the camera
};

// Every `step_px`-th pixel with depth and a normal (from the neighbours `step_px` away). Pixels next to a depth
// edge (second difference of the depth over +-step_px above max_edge_fraction of the depth) are skipped: their
// normals mix two surfaces.
PointCloud cloud_from_depth(const data::ImageF32& depth_m, const Intrinsics& k, int step_px,
                            double max_edge_fraction = 0.015);

struct IcpLevel {
  int step_px = 8;
  double max_distance_m = 0.05;  // correspondences farther apart are not used
  int iterations = 10;
};
struct IcpOptions {
  // Coarse to fine: few points and a wide capture range first, then dense points and a tight one. Pixel steps are
  // for 640-pixel-wide images and scale with the width (at least 1).
  std::vector<IcpLevel> levels = {{16, 0.04, 10}, {8, 0.015, 10}, {4, 0.006, 8}};
  int min_correspondences = 100;
  double huber_m = 0.003;  // residuals beyond this are down-weighted (depth noise, small overlap changes)
  // Weight of one matched feature (point to point) against one point-to-plane residual: (plane sigma / feature
  // sigma)^2, about (0.6 mm / 3 mm)^2. The features hold the motion along a plane (the table) that the depth alone
  // leaves free.
  double feature_weight = 0.04;
};

// Matched feature points (source and target frames, pairwise) that join the depth residuals.
struct FeatureAnchors {
  std::vector<Eigen::Vector3d> source_m, target_m;
};
struct IcpResult {
  bool ok = false;  // enough correspondences at every level
  Eigen::Isometry3d target_from_source = Eigen::Isometry3d::Identity();
  double rms_m = 0;         // point-to-plane, at the finest level
  int correspondences = 0;  // at the finest level
  double overlap = 0;       // fraction of the finest source points that found a target point
  // Gauss-Newton information of target_from_source at the finest level, J^T W J / rms^2, for a left perturbation
  // (T' = exp(d) T, d = rotation then translation, in the target frame); counts the feature anchors too.
  Matrix6d information = Matrix6d::Zero();
};

// Aligns `source` to `target` (both full-resolution depth images of the same camera), starting at `initial`.
IcpResult icp_point_to_plane(const data::ImageF32& source_depth_m, const data::ImageF32& target_depth_m,
                             const Intrinsics& k, const Eigen::Isometry3d& initial, const IcpOptions& options = {},
                             const FeatureAnchors& anchors = {});
// One level on given clouds (the target needs normals); exposed for the tests.
IcpResult icp_point_to_plane(const PointCloud& source, const PointCloud& target, const Eigen::Isometry3d& initial,
                             const IcpLevel& level, const IcpOptions& options = {}, const FeatureAnchors& anchors = {});

}  // namespace vkp::label
