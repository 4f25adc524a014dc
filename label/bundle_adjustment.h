#pragma once
// Bundle adjustment of the camera poses and the 3-D feature points on the reprojection error (the STPose paper's eq. 2:
// min sum_ij sigma_ij ||u_ij - v_ij||, sigma_ij = 1 where point j is seen in frame i), with a Huber loss. RGB-D
// frames also measure each point's depth, which is added as a residual; the relative poses of the pose graph
// enter as priors so the dense ICP alignment is not thrown away where a frame has few features. Frame 0 is fixed.
#include <vector>

#include "label/geometry.h"
#include "label/pose_graph.h"

namespace vkp::label {

struct Observation {
  int frame = 0, point = 0;
  Eigen::Vector2d pixel;  // measured
  double depth_m = 0;     // measured camera z, 0 = none
  bool marker_corner = false;  // an ArUco corner (sub-pixel, stable across views) rather than a SIFT keypoint
  double size_px = 0;          // of a SIFT keypoint: its position noise is taken proportional to it
};

struct BundleProblem {
  Intrinsics k;
  std::vector<Eigen::Isometry3d> world_from_frame;  // optimized in place
  std::vector<Eigen::Vector3d> points_world_m;      // optimized in place
  std::vector<Observation> observations;
  std::vector<PoseEdge> pose_priors;  // relative poses (the pose graph's edges), may be empty
};

struct BundleOptions {
  // Looser than SIFT's own precision: keypoints of a minified (aliased) texture move with the viewpoint.
  double pixel_sigma = 2.0;
  // SIFT keypoints' sigma grows with their size, pixel_sigma * max(1, size / sift_reference_size_px) (0 turns it
  // off): a large keypoint is a blob whose DoG extremum slides over the surface as the view changes.
  double sift_reference_size_px = 4.0;
  double marker_pixel_sigma = 0.5;  // of ArUco corners (border lines intersected: sub-pixel, stable across views)
  double depth_sigma_fraction = 0.003;  // of the depth: RGB-D noise grows with distance
  double huber_sigmas = 2.0;            // on the whitened residual
  double prior_weight = 2.0;            // multiplies the priors' 1/sigma
  // Cauchy scale of the loop-closure priors before the weight, the pose graph's (PoseGraphOptions::robust_scale):
  // the prior term is then prior_weight^2 times the pose graph's own objective.
  double loop_robust_scale = 3.0;
  int max_iterations = 50;
};
struct BundleReport {
  double rms_reprojection_before_px = 0, rms_reprojection_after_px = 0;
  int observations = 0, points = 0, iterations = 0;
};

BundleReport bundle_adjust(BundleProblem& problem, const BundleOptions& options = {});

// RMS reprojection error of all observations (points behind a camera count as failed: infinite).
double rms_reprojection_px(const BundleProblem& problem);

}  // namespace vkp::label
