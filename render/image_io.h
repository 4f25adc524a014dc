#pragma once
// PNG output of rendered images (OpenCV inside the .cpp only): RGB, a coloured depth map, the mask, BOP-style
// 16-bit depth, and the object's contour drawn over a background photo.
#include <cstdint>
#include <string>
#include <vector>

namespace vkp {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // interleaved, row-major
};

RgbImage read_rgb_image(const std::string& path);  // any format OpenCV reads; fails naming the file
void write_png(const std::string& path, const RgbImage& image);
// planar [3, H, W] floats in [0, 1] -> 8-bit
RgbImage planar_to_rgb8(const std::vector<float>& planar, int width, int height);
// Near is warm, far is cool (OpenCV's TURBO map over the depth range of the covered pixels); empty pixels black.
RgbImage colorize_depth(const std::vector<float>& depth_mm, int width, int height);
// The outline of mask > 0.5 drawn in green over `background` (resized to width x height).
RgbImage contour_overlay(const RgbImage& background, const std::vector<float>& mask, int width, int height);
void write_mask_png(const std::string& path, const std::vector<float>& mask, int width, int height);  // 0 / 255
// uint16 depth / depth_scale_mm per pixel (BOP: depth_scale 1.0 means millimetres), 0 where empty.
void write_depth_png16(const std::string& path, const std::vector<float>& depth_mm, int width, int height,
                       double depth_scale_mm = 1.0);

}  // namespace vkp
