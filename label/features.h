#pragma once
// Sparse features of one RGB-D frame (the STPose paper's section 3.4): ArUco marker corners, matched by their id, fused
// with SIFT keypoints, matched by descriptor; each lifted to a 3-D point of the camera frame with the depth image.
// OpenCV stays inside features.cpp.
#include <cstddef>  // data/image.h uses size_t without including it
#include <cstdint>
#include <vector>

#include "data/image.h"
#include "label/geometry.h"

namespace vkp::label {

struct Feature {
  Eigen::Vector2d pixel;    // sub-pixel image position
  Eigen::Vector3d point_m;  // camera frame
  int marker_corner = -1;   // marker id * 4 + corner index for ArUco corners, -1 for SIFT keypoints
  double size_px = 0;       // SIFT keypoint diameter (its localization noise grows with it); 0 for marker corners
};

struct FrameFeatures {
  std::vector<Feature> features;
  std::vector<float> descriptors;  // kDescriptorSize per feature, in feature order (zeros for marker corners)
  int marker_count = 0;            // markers detected (before the depth test)
  int sift_count = 0;              // SIFT keypoints kept (after the depth test)
  static constexpr int kDescriptorSize = 128;
};

struct FeatureOptions {
  int max_sift_features = 1000;
  // The surface test: a point is kept when every depth of the window around it exists and lies within
  // max_depth_spread_fraction of its own depth. Points on occlusion edges (whose depth belongs to another surface)
  // and in holes of the depth image are dropped, since their 3-D position is not that of the pixel's surface.
  int depth_window_radius_px = 2;
  double max_depth_spread_fraction = 0.02;
  bool aruco = true;
  // ArUco corner refinement: the lines of the marker's border fitted, moved out by the half pixel between the
  // dark pixels' centres and the edge, and intersected (contour), or OpenCV's
  // corner-point search (subpix), which is made for saddle points and is pulled off a square's outer corner by
  // an amount that changes with the view; on the 300-frame synthetic sequence the bundle adjustment with subpix
  // corners was worse than the pose graph, with contour corners it is better.
  bool marker_contour_refinement = true;
};

// rgb: 3-channel RGB; depth: metres, 0 = no depth.
FrameFeatures extract_features(const data::ImageU8& rgb, const data::ImageF32& depth_m, const Intrinsics& k,
                               const FeatureOptions& options = {});

// Marker `id` of the dictionary extract_features detects (ArUco 4x4, 250 ids), black on white with a one-cell
// white quiet zone, side_px x side_px grey: the synthetic sequences print these on their table.
data::ImageU8 marker_image(int id, int side_px);
constexpr int kMarkerIds = 250;

// The depth of pixel (u, v) when it passes the surface test, else 0.
double surface_depth_m(const data::ImageF32& depth_m, double u_px, double v_px, const FeatureOptions& options);

}  // namespace vkp::label
