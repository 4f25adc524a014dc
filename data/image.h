#pragma once
// Plain images for the dataset readers and writers, so OpenCV stays inside the .cpp files.
#include <cstdint>
#include <vector>

namespace vkp::data {

// Row-major, channels interleaved (HWC); colour images are RGB order (OpenCV's BGR is converted at the boundary).
template <typename T>
struct Image {
  int width = 0, height = 0, channels = 0;
  std::vector<T> pixels;

  Image() = default;
  Image(int w, int h, int c, T fill = T()) : width(w), height(h), channels(c), pixels(size_t(w) * h * c, fill) {}
  T& at(int x, int y, int c = 0) { return pixels[(size_t(y) * width + x) * channels + c]; }
  const T& at(int x, int y, int c = 0) const { return pixels[(size_t(y) * width + x) * channels + c]; }
};

using ImageU8 = Image<uint8_t>;
using ImageF32 = Image<float>;

}  // namespace vkp::data
