// Feature positions of label/features.h: SIFT keypoints where the feature is (OpenCV's quarter-pixel bias removed),
// lifted to 3-D with the depth.
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace vkp::label
