// correlation through the op harness (forward vs float64, gradients of both inputs vs central differences, odd
// sizes and displacements reaching past the image), plus hand-computed values, a shifted copy and argument errors.
#include "layers/ops/correlation.h"

#include <gtest/gtest.h>

#include <cmath>

#include "op_harness.h"
#include "reference/correlation_ref.h"
#include "test_support.h"

namespace vkp::test {
namespace {

OpCase correlation_case(Shape s, int64_t d) {
  OpCase c;
  c.name = "correlation/" + shape_str(s) + "_d" + std::to_string(d);
  c.input_shapes = {s, s};
  c.build = [d](Graph&, const std::vector<Tensor>& x) { return correlation(x[0], x[1], d); };
  c.reference = [s, d](const std::vector<Values>& x) { return ref::correlation(x[0], x[1], s, d); };
  return c;
}

VKPOSE_OP_CASES(correlation) {
  return {
      correlation_case({2, 3, 5, 7}, 1),
      correlation_case({1, 4, 6, 5}, 2),
      // The displacement exceeds the image height: most vertical taps fall outside.
      correlation_case({2, 5, 3, 4}, 2),
      // Zero displacement: the channel mean of a * b.
      correlation_case({1, 2, 7, 7}, 0),
  };
}

TEST(Correlation, HandComputedValues) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.input("a", {1, 2, 3, 3});
  Tensor b = g.input("b", {1, 2, 3, 3});
  g.write(a, {1, 2, 3, 4, 5, 6, 7, 8, 9, 2, 2, 2, 2, 2, 2, 2, 2, 2});
  g.write(b, {9, 8, 7, 6, 5, 4, 3, 2, 1, 1, 0, 2, 0, 3, 0, 4, 0, 5});
  std::vector<float> y = g.read(correlation(a, b, 1));
  ASSERT_EQ(y.size(), size_t(9 * 9));
  // Channel k = (dy + 1) * 3 + (dx + 1), pixel (row, col).
  auto at = [&](int dy, int dx, int row, int col) { return y[size_t((((dy + 1) * 3 + dx + 1) * 3 + row) * 3 + col)]; };
  EXPECT_FLOAT_EQ(at(0, 0, 1, 1), (5 * 5 + 2 * 3) / 2.0f);   // centre, no displacement: 15.5
  EXPECT_FLOAT_EQ(at(0, 1, 0, 0), (1 * 8 + 2 * 0) / 2.0f);   // b one to the right: 4
  EXPECT_FLOAT_EQ(at(1, 1, 0, 0), (1 * 5 + 2 * 3) / 2.0f);   // b down-right: 5.5
  EXPECT_FLOAT_EQ(at(-1, 1, 2, 0), (7 * 5 + 2 * 3) / 2.0f);  // b up-right: 20.5
  EXPECT_FLOAT_EQ(at(-1, -1, 0, 0), 0.0f);                   // above-left of the image: zero padding
  EXPECT_FLOAT_EQ(at(1, 0, 2, 1), 0.0f);                     // below the image
}

// b is a shifted one pixel to the right, so displacement (dy, dx) = (0, +1) finds a's own pixel: the channel mean
// of a^2, except in the last column, where b's neighbour is padding.
TEST(Correlation, ShiftedCopyMatchesTheMeanSquare) {
  const int C = 3, H = 4, W = 5, d = 2;
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.input("a", {1, C, H, W});
  Tensor b = g.input("b", {1, C, H, W});
  std::vector<float> va(size_t(C * H * W)), vb(va.size(), 0.0f);
  for (size_t i = 0; i < va.size(); ++i) va[i] = float(std::sin(0.37 * double(i) + 0.2));
  for (int c = 0; c < C; ++c)
    for (int r = 0; r < H; ++r)
      for (int x = 1; x < W; ++x) vb[size_t((c * H + r) * W + x)] = va[size_t((c * H + r) * W + x - 1)];
  g.write(a, va);
  g.write(b, vb);
  std::vector<float> y = g.read(correlation(a, b, d));
  const int k = (0 + d) * (2 * d + 1) + (1 + d);
  for (int r = 0; r < H; ++r)
    for (int x = 0; x < W; ++x) {
      float mean_sq = 0;
      for (int c = 0; c < C; ++c) mean_sq += va[size_t((c * H + r) * W + x)] * va[size_t((c * H + r) * W + x)];
      mean_sq /= float(C);
      const float got = y[size_t((k * H + r) * W + x)];
      if (x + 1 < W)
        EXPECT_NEAR(got, mean_sq, 1e-6) << "pixel " << r << ", " << x;
      else
        EXPECT_EQ(got, 0.0f) << "pixel " << r << ", " << x;
    }
}

TEST(Correlation, ErrorsNameTheOpAndTheTensors) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.input("features1", {2, 3, 8, 8});
  expect_error([&] { correlation(a, g.input("features2", {2, 3, 8, 6}), 1); },
               {"correlation", "features1", "features2", "[2, 3, 8, 6]"});
  expect_error([&] { correlation(g.input("flat", {3, 8, 8}), g.input("flat2", {3, 8, 8}), 1); },
               {"correlation", "flat", "[3, 8, 8]"});
  expect_error([&] { correlation(a, g.input("features3", {2, 3, 8, 8}), -1); },
               {"correlation", "max_displacement", "features1", "features3"});
}

}  // namespace
}  // namespace vkp::test
