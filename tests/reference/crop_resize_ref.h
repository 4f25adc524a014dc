#pragma once
// Float64 reference of crop_resize (layers/ops/crop_resize.h), written from its definition: output (j, i) of item
// n samples the image at x = x0 - 0.5 + (i + 0.5) w / W_out, y likewise, bilinearly with zeros outside.
#include <cmath>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

inline std::vector<double> crop_resize(const std::vector<double>& image, const Shape& s,
                                       const std::vector<double>& crops, int64_t out_h, int64_t out_w) {
  std::vector<double> y;
  auto pixel = [&](int64_t plane, int64_t r, int64_t c) {
    return (r < 0 || r >= s[2] || c < 0 || c >= s[3]) ? 0.0 : image[size_t((plane * s[2] + r) * s[3] + c)];
  };
  for (int64_t n = 0; n < s[0]; ++n) {
    const double x0 = crops[size_t(4 * n)], y0 = crops[size_t(4 * n + 1)], w = crops[size_t(4 * n + 2)],
                 h = crops[size_t(4 * n + 3)];
    for (int64_t c = 0; c < s[1]; ++c)
      for (int64_t j = 0; j < out_h; ++j)
        for (int64_t i = 0; i < out_w; ++i) {
          const double px = x0 - 0.5 + (double(i) + 0.5) * w / double(out_w);
          const double py = y0 - 0.5 + (double(j) + 0.5) * h / double(out_h);
          const int64_t lx = int64_t(std::floor(px)), ly = int64_t(std::floor(py));
          const double ax = px - double(lx), ay = py - double(ly);
          const int64_t plane = n * s[1] + c;
          y.push_back((1 - ay) * ((1 - ax) * pixel(plane, ly, lx) + ax * pixel(plane, ly, lx + 1)) +
                      ay * ((1 - ax) * pixel(plane, ly + 1, lx) + ax * pixel(plane, ly + 1, lx + 1)));
        }
  }
  return y;
}

}  // namespace vkp::ref
