// Feature positions of label/features.h: SIFT keypoints where the feature is (OpenCV's quarter-pixel bias removed),
// lifted to 3-D with the depth.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "label/features.h"

namespace vkp::label {
namespace {

// A bright Gaussian blob (sigma 4 px) centred at (x0, y0) on a grey 200x160 image, and a flat depth of 1 m.
data::ImageU8 blob_image(double x0, double y0) {
  data::ImageU8 rgb(200, 160, 3);
  for (int y = 0; y < rgb.height; ++y)
    for (int x = 0; x < rgb.width; ++x) {
      const double r2 = (x - x0) * (x - x0) + (y - y0) * (y - y0);
      const auto v = uint8_t(std::lround(40 + 200 * std::exp(-r2 / (2 * 16.0))));
      for (int c = 0; c < 3; ++c) rgb.pixels[size_t((y * rgb.width + x) * 3 + c)] = v;
    }
  return rgb;
}

TEST(LabelFeatures, SiftKeypointsSitOnTheBlobCentre) {
  const Intrinsics k{500, 500, 99.5, 79.5};
  data::ImageF32 depth(200, 160, 1);
  for (float& d : depth.pixels) d = 1.0f;
  FeatureOptions options;
  options.aruco = false;
  for (const auto& [x0, y0] : {std::pair{100.0, 80.0}, {100.3, 79.6}, {87.5, 91.25}}) {
    const FrameFeatures f = extract_features(blob_image(x0, y0), depth, k, options);
    int near = 0;
    for (const Feature& feature : f.features) {
      if (std::abs(feature.pixel.x() - x0) > 2 || std::abs(feature.pixel.y() - y0) > 2) continue;
      ++near;
      // Without the correction both coordinates are 0.23-0.27 px too large.
      EXPECT_NEAR(feature.pixel.x(), x0, 0.08) << "blob at " << x0 << ", " << y0;
      EXPECT_NEAR(feature.pixel.y(), y0, 0.08) << "blob at " << x0 << ", " << y0;
      EXPECT_NEAR(feature.point_m.x(), (feature.pixel.x() - k.cx) / k.fx, 1e-9);
      EXPECT_NEAR(feature.point_m.z(), 1.0, 1e-6);
    }
    EXPECT_GT(near, 0) << "no keypoint at the blob " << x0 << ", " << y0;
  }
}

// Marker `id` seen through the homography H (marker-image pixels to output pixels, both with integer pixel centres),
// 4x4 supersampled per pixel as a camera integrates light, on a 320x240 image.
data::ImageU8 warped_marker(int id, int side_px, const Eigen::Matrix3d& H) {
  const data::ImageU8 marker = marker_image(id, side_px);
  const Eigen::Matrix3d H_inv = H.inverse();
  data::ImageU8 rgb(320, 240, 3, 255);
  for (int y = 0; y < rgb.height; ++y)
    for (int x = 0; x < rgb.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < 4; ++sy)
        for (int sx = 0; sx < 4; ++sx) {
          const Eigen::Vector3d m = H_inv * Eigen::Vector3d(x - 0.375 + 0.25 * sx, y - 0.375 + 0.25 * sy, 1);
          const int u = int(std::lround(m.x() / m.z())), v = int(std::lround(m.y() / m.z()));
          sum += (u >= 0 && v >= 0 && u < side_px && v < side_px) ? marker.at(u, v) : 255;
        }
      for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = uint8_t(std::lround(sum / 16));
    }
  return rgb;
}

// The corners of a marker under perspective: where the fitted border lines, moved out by half a pixel, meet. Within
// 0.2 px of the true corners (the lines through the dark pixels' centres alone meet 0.62-0.66 px inside them; the
// 4x4 supersampling of the rendering leaves about a tenth of a pixel).
TEST(LabelFeatures, MarkerCornersSitOnTheTrueCornersUnderPerspective) {
  const int id = 17, side = 64;
  Eigen::Matrix3d H;  // 2.2x scale, a rotation of ~20 degrees, a perspective foreshortening
  H << 2.0, -0.8, 95.3, 0.7, 1.9, 38.6, 0.0011, -0.0007, 1.0;
  const data::ImageU8 rgb = warped_marker(id, side, H);
  data::ImageF32 depth(rgb.width, rgb.height, 1);
  for (float& d : depth.pixels) d = 1.0f;
  const FrameFeatures f = extract_features(rgb, depth, {300, 300, 159.5, 119.5});
  ASSERT_EQ(f.marker_count, 1);
  // The marker's black square spans pixels offset .. offset + inner - 1: its corners lie half a pixel outside.
  const int inner = side * 6 / 8, offset = (side - inner) / 2;
  const double lo = offset - 0.5, hi = offset + inner - 0.5;
  const Eigen::Vector2d square[4] = {{lo, lo}, {hi, lo}, {hi, hi}, {lo, hi}};  // ArUco's order: clockwise from top-left
  int corners = 0;
  for (const Feature& feature : f.features) {
    if (feature.marker_corner < 0) continue;
    ASSERT_EQ(feature.marker_corner / 4, id);
    const Eigen::Vector3d t = H * square[feature.marker_corner % 4].homogeneous();
    const Eigen::Vector2d truth = t.hnormalized();
    EXPECT_LT((feature.pixel - truth).norm(), 0.2) << "corner " << feature.marker_corner % 4 << " at "
                                                   << feature.pixel.transpose() << ", truth " << truth.transpose();
    ++corners;
  }
  EXPECT_EQ(corners, 4);
}

}  // namespace
}  // namespace vkp::label
