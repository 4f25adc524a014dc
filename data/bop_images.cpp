// BOP images through OpenCV: RGB (BGR at the OpenCV boundary), uint16 depth in depth_scale mm units, 0/255 masks.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "data/bop.h"
#include "data/text_io.h"
#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp::bop {

namespace {

cv::Mat read_image(const std::string& path, int flags) {
  if (!std::filesystem::exists(path)) vkp::fail("{}: no such image", path);
  cv::Mat m = cv::imread(path, flags);
  if (m.empty()) vkp::fail("{}: cannot decode the image", path);
  return m;
}

void write_image(const std::string& path, const cv::Mat& m) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  // Through a temp file and a rename: an interrupted writer never leaves a truncated PNG behind.
  const std::string temp = temp_path_beside(path);
  bool ok = false;
  try {
    ok = cv::imwrite(temp, m);
  } catch (const cv::Exception& e) {
    std::remove(temp.c_str());
    vkp::fail("{}: cannot write the image: {}", path, e.what());
  }
  if (!ok) {
    std::remove(temp.c_str());
    vkp::fail("{}: cannot write the image", path);
  }
  replace_with(temp, path);
}

data::ImageU8 from_mat_u8(const cv::Mat& m) {
  data::ImageU8 image(m.cols, m.rows, m.channels());
  for (int y = 0; y < m.rows; ++y)
    std::copy_n(m.ptr<uint8_t>(y), size_t(m.cols) * m.channels(),
                image.pixels.data() + size_t(y) * m.cols * m.channels());
  return image;
}

void check_shape(const std::string& path, const data::ImageU8& image, int channels) {
  if (image.channels != channels || image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != size_t(image.width) * image.height * image.channels)
    vkp::fail("{}: image is {}x{}x{} with {} values, expected {} channels", path, image.width, image.height,
              image.channels, image.pixels.size(), channels);
}

}  // namespace

data::ImageU8 read_rgb(const std::string& path) {
  cv::Mat bgr = read_image(path, cv::IMREAD_COLOR), rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return from_mat_u8(rgb);
}

data::ImageF32 read_depth(const std::string& path, double depth_scale) {
  const cv::Mat m = read_image(path, cv::IMREAD_ANYDEPTH);
  if (m.type() != CV_16UC1) vkp::fail("{}: depth must be a 1-channel uint16 PNG (OpenCV type {})", path, m.type());
  data::ImageF32 depth(m.cols, m.rows, 1);
  const double to_m = depth_scale * 1e-3;
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) depth.at(x, y) = float(m.at<uint16_t>(y, x) * to_m);
  return depth;
}

data::ImageU8 read_mask(const std::string& path) {
  const cv::Mat m = read_image(path, cv::IMREAD_GRAYSCALE);
  return from_mat_u8(m);
}

void write_rgb(const std::string& path, const data::ImageU8& rgb) {
  check_shape(path, rgb, 3);
  cv::Mat view(rgb.height, rgb.width, CV_8UC3, const_cast<uint8_t*>(rgb.pixels.data())), bgr;
  cv::cvtColor(view, bgr, cv::COLOR_RGB2BGR);
  write_image(path, bgr);
}

void write_depth(const std::string& path, const data::ImageF32& depth_m, double depth_scale) {
  if (depth_m.channels != 1 || depth_m.pixels.size() != size_t(depth_m.width) * depth_m.height)
    vkp::fail("{}: depth image must have 1 channel", path);
  if (!(depth_scale > 0)) vkp::fail("{}: depth_scale {} must be positive", path, depth_scale);
  cv::Mat m(depth_m.height, depth_m.width, CV_16UC1);
  for (int y = 0; y < depth_m.height; ++y)
    for (int x = 0; x < depth_m.width; ++x) {
      const double units = std::round(double(depth_m.at(x, y)) * 1e3 / depth_scale);
      if (!(units >= 0 && units <= 65535))
        vkp::fail("{}: depth {} m at pixel ({}, {}) does not fit uint16 with depth_scale {}", path, depth_m.at(x, y), x,
                  y, depth_scale);
      m.at<uint16_t>(y, x) = uint16_t(units);
    }
  write_image(path, m);
}

void write_mask(const std::string& path, const data::ImageU8& mask) {
  check_shape(path, mask, 1);
  write_image(path, cv::Mat(mask.height, mask.width, CV_8UC1, const_cast<uint8_t*>(mask.pixels.data())));
}

}  // namespace vkp::bop
