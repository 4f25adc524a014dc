#include "render/image_io.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "runtime/error.h"

namespace vkp {

namespace {

cv::Mat to_bgr(const RgbImage& image) {
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(image.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

RgbImage from_bgr(const cv::Mat& bgr) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  RgbImage out;
  out.width = rgb.cols;
  out.height = rgb.rows;
  out.rgb.resize(size_t(rgb.cols) * size_t(rgb.rows) * 3);
  for (int y = 0; y < rgb.rows; ++y)
    std::copy_n(rgb.ptr<uint8_t>(y), size_t(rgb.cols) * 3, &out.rgb[size_t(y) * size_t(rgb.cols) * 3]);
  return out;
}

void check_size(const char* what, size_t have, size_t want) {
  if (have != want) fail("{}: {} values given, the image needs {}", what, have, want);
}

void write(const std::string& path, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    fail("cannot write '{}': {}", path, e.what());
  }
  if (!ok) fail("cannot write '{}'", path);
}

}  // namespace

RgbImage read_rgb_image(const std::string& path) {
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) fail("image '{}' cannot be read", path);
  return from_bgr(image);
}

void write_png(const std::string& path, const RgbImage& image) {
  check_size("write_png", image.rgb.size(), size_t(image.width) * size_t(image.height) * 3);
  write(path, to_bgr(image));
}

RgbImage planar_to_rgb8(const std::vector<float>& planar, int width, int height) {
  size_t hw = size_t(width) * size_t(height);
  check_size("planar_to_rgb8", planar.size(), 3 * hw);
  RgbImage out{width, height, std::vector<uint8_t>(3 * hw)};
  for (size_t i = 0; i < hw; ++i)
    for (size_t c = 0; c < 3; ++c)
      out.rgb[3 * i + c] = uint8_t(std::lround(std::clamp(planar[c * hw + i], 0.0f, 1.0f) * 255.0f));
  return out;
}

RgbImage colorize_depth(const std::vector<float>& depth_mm, int width, int height) {
  size_t hw = size_t(width) * size_t(height);
  check_size("colorize_depth", depth_mm.size(), hw);
  float lo = INFINITY, hi = -INFINITY;
  for (float d : depth_mm)
    if (d > 0) lo = std::min(lo, d), hi = std::max(hi, d);
  cv::Mat gray(height, width, CV_8U, cv::Scalar(0));
  for (size_t i = 0; i < hw; ++i)
    if (depth_mm[i] > 0)
      gray.data[i] = uint8_t(255 - std::lround(hi > lo ? 254.0 * (depth_mm[i] - lo) / (hi - lo) : 0.0));
  cv::Mat colored;
  cv::applyColorMap(gray, colored, cv::COLORMAP_TURBO);
  for (size_t i = 0; i < hw; ++i)
    if (!(depth_mm[i] > 0)) colored.at<cv::Vec3b>(int(i / size_t(width)), int(i % size_t(width))) = cv::Vec3b(0, 0, 0);
  return from_bgr(colored);
}

RgbImage contour_overlay(const RgbImage& background, const std::vector<float>& mask, int width, int height) {
  check_size("contour_overlay", mask.size(), size_t(width) * size_t(height));
  cv::Mat bgr = to_bgr(background);
  if (bgr.cols != width || bgr.rows != height) cv::resize(bgr, bgr, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  cv::Mat m(height, width, CV_8U);
  for (size_t i = 0; i < mask.size(); ++i) m.data[i] = mask[i] > 0.5f ? 255 : 0;
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(m, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  cv::drawContours(bgr, contours, -1, cv::Scalar(0, 255, 0), std::max(1, width / 320), cv::LINE_AA);
  return from_bgr(bgr);
}

void write_mask_png(const std::string& path, const std::vector<float>& mask, int width, int height) {
  check_size("write_mask_png", mask.size(), size_t(width) * size_t(height));
  cv::Mat m(height, width, CV_8U);
  for (size_t i = 0; i < mask.size(); ++i) m.data[i] = mask[i] > 0.5f ? 255 : 0;
  write(path, m);
}

void write_depth_png16(const std::string& path, const std::vector<float>& depth_mm, int width, int height,
                       double depth_scale_mm) {
  check_size("write_depth_png16", depth_mm.size(), size_t(width) * size_t(height));
  cv::Mat d(height, width, CV_16U);
  for (size_t i = 0; i < depth_mm.size(); ++i)
    d.at<uint16_t>(int(i / size_t(width)), int(i % size_t(width))) =
        uint16_t(std::clamp(std::lround(depth_mm[i] / depth_scale_mm), 0l, 65535l));
  write(path, d);
}

}  // namespace vkp
