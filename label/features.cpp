// ArUco + SIFT features lifted to 3-D (features.h).
#include "label/features.h"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/aruco.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "runtime/error.h"

namespace vkp::label {

namespace {

cv::Ptr<cv::aruco::Dictionary> marker_dictionary() {
  return cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_250);
}

cv::Mat grey_of(const data::ImageU8& rgb) {
  if (rgb.channels != 3) fail("extract_features: expected an RGB image, got {} channels", rgb.channels);
  cv::Mat colour(rgb.height, rgb.width, CV_8UC3, const_cast<uint8_t*>(rgb.pixels.data()));
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_RGB2GRAY);
  return grey;
}

// The contour refinement fits the border lines through the centres of the marker's outermost dark pixels, half a
// pixel inside its true edges: each line moved out by half a pixel, the corners re-intersected.
std::array<Eigen::Vector2d, 4> grown_by_half_a_pixel(const std::array<Eigen::Vector2d, 4>& quad) {
  const Eigen::Vector2d centre = (quad[0] + quad[1] + quad[2] + quad[3]) / 4;
  std::array<Eigen::Vector2d, 4> normal;  // outward unit normal of edge i -> i + 1
  std::array<double, 4> offset;           // the moved line: normal . x = offset
  for (size_t i = 0; i < 4; ++i) {
    const Eigen::Vector2d a = quad[i], d = (quad[(i + 1) % 4] - a).normalized();
    normal[i] = Eigen::Vector2d(d.y(), -d.x());
    if (normal[i].dot(a - centre) < 0) normal[i] = -normal[i];
    offset[i] = normal[i].dot(a) + 0.5;
  }
  std::array<Eigen::Vector2d, 4> grown;
  for (size_t i = 0; i < 4; ++i) {
    const size_t before = (i + 3) % 4;  // corner i joins edges i - 1 and i
    Eigen::Matrix2d A;
    A.row(0) = normal[before].transpose();
    A.row(1) = normal[i].transpose();
    const double det = A.determinant();
    grown[i] = std::abs(det) < 1e-9 ? quad[i] : Eigen::Vector2d(A.inverse() * Eigen::Vector2d(offset[before], offset[i]));
  }
  return grown;
}

}  // namespace

double surface_depth_m(const data::ImageF32& depth_m, double u_px, double v_px, const FeatureOptions& options) {
  const int u = int(std::lround(u_px)), v = int(std::lround(v_px)), r = options.depth_window_radius_px;
  if (u - r < 0 || v - r < 0 || u + r >= depth_m.width || v + r >= depth_m.height) return 0;
  const double centre = depth_m.at(u, v);
  if (!(centre > 0)) return 0;
  const double tolerance = options.max_depth_spread_fraction * centre;
  for (int y = v - r; y <= v + r; ++y)
    for (int x = u - r; x <= u + r; ++x) {
      const double d = depth_m.at(x, y);
      if (!(d > 0) || std::abs(d - centre) > tolerance) return 0;
    }
  return centre;
}

data::ImageU8 marker_image(int id, int side_px) {
  if (id < 0 || id >= kMarkerIds) fail("marker_image: id {} outside 0..{}", id, kMarkerIds - 1);
  // 4x4 cells + 1 black border cell each side + 1 white quiet-zone cell each side = 8 cells across.
  const int inner = side_px * 6 / 8;
  cv::Mat marker;
  cv::aruco::drawMarker(marker_dictionary(), id, inner, marker, 1);
  cv::Mat framed(side_px, side_px, CV_8UC1, cv::Scalar(255));
  const int offset = (side_px - inner) / 2;
  marker.copyTo(framed(cv::Rect(offset, offset, inner, inner)));
  data::ImageU8 image(side_px, side_px, 1);
  for (int y = 0; y < side_px; ++y) std::copy_n(framed.ptr<uint8_t>(y), side_px, &image.at(0, y));
  return image;
}

FrameFeatures extract_features(const data::ImageU8& rgb, const data::ImageF32& depth_m, const Intrinsics& k,
                               const FeatureOptions& options) {
  if (rgb.width != depth_m.width || rgb.height != depth_m.height)
    fail("extract_features: rgb {}x{} and depth {}x{} differ", rgb.width, rgb.height, depth_m.width, depth_m.height);
  const cv::Mat grey = grey_of(rgb);
  FrameFeatures out;
  auto add = [&](const Eigen::Vector2d& pixel, int marker_corner, const float* descriptor, double size_px = 0) {
    const double z = surface_depth_m(depth_m, pixel.x(), pixel.y(), options);
    if (z <= 0) return false;
    out.features.push_back({pixel, k.back_project(pixel.x(), pixel.y(), z), marker_corner, size_px});
    const size_t at = out.descriptors.size();
    out.descriptors.resize(at + FrameFeatures::kDescriptorSize, 0.0f);
    if (descriptor) std::copy_n(descriptor, FrameFeatures::kDescriptorSize, out.descriptors.begin() + long(at));
    return true;
  };

  if (options.aruco) {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::Ptr<cv::aruco::DetectorParameters> parameters = cv::aruco::DetectorParameters::create();
    parameters->cornerRefinementMethod =
        options.marker_contour_refinement ? cv::aruco::CORNER_REFINE_CONTOUR : cv::aruco::CORNER_REFINE_SUBPIX;
    cv::aruco::detectMarkers(grey, marker_dictionary(), corners, ids, parameters);
    out.marker_count = int(ids.size());
    for (size_t m = 0; m < ids.size(); ++m) {
      std::array<Eigen::Vector2d, 4> quad;
      for (int c = 0; c < 4; ++c) quad[size_t(c)] = Eigen::Vector2d(corners[m][size_t(c)].x, corners[m][size_t(c)].y);
      if (options.marker_contour_refinement) quad = grown_by_half_a_pixel(quad);
      for (int c = 0; c < 4; ++c) add(quad[size_t(c)], ids[m] * 4 + c, nullptr);
    }
  }

  // OpenCV doubles the image first with bilinear interpolation that aligns pixel centres, then reports keypoints
  // of the doubled grid halved: every keypoint sits a quarter pixel right of and below its feature (opencv/opencv
  // issue 23123; measured by LabelFeatures.SiftKeypointsSitOnTheBlobCentre). Reprojection errors in the bundle
  // adjustment would otherwise carry that bias.
  constexpr double kSiftBiasPx = 0.25;
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create(options.max_sift_features);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  sift->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  for (size_t i = 0; i < keypoints.size(); ++i)
    if (add(Eigen::Vector2d(keypoints[i].pt.x - kSiftBiasPx, keypoints[i].pt.y - kSiftBiasPx), -1,
            descriptors.ptr<float>(int(i)), keypoints[i].size))
      ++out.sift_count;
  return out;
}

}  // namespace vkp::label
