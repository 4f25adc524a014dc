#pragma once
// Float64 reference of correlation (layers/ops/correlation.h), written from its definition:
// out[n, k, y, x] = (1/C) sum_c a[n, c, y, x] b[n, c, y + dy, x + dx], k = (dy + d)(2d + 1) + (dx + d), b zero
// outside the image.
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

inline std::vector<double> correlation(const std::vector<double>& a, const std::vector<double>& b, const Shape& s,
                                       int64_t d) {
  const int64_t N = s[0], C = s[1], H = s[2], W = s[3];
  auto at = [&](const std::vector<double>& t, int64_t n, int64_t c, int64_t y, int64_t x) {
    return t[size_t(((n * C + c) * H + y) * W + x)];
  };
  std::vector<double> out;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t dy = -d; dy <= d; ++dy)
      for (int64_t dx = -d; dx <= d; ++dx)
        for (int64_t y = 0; y < H; ++y)
          for (int64_t x = 0; x < W; ++x) {
            double sum = 0;
            if (y + dy >= 0 && y + dy < H && x + dx >= 0 && x + dx < W)
              for (int64_t c = 0; c < C; ++c) sum += at(a, n, c, y, x) * at(b, n, c, y + dy, x + dx);
            out.push_back(sum / double(C));
          }
  return out;
}

}  // namespace vkp::ref
