// Bilinear pooling through the op harness (one and two feature maps, odd sizes, each normalization switched on and
// off, rows long enough for several partial-sum chunks), plus the properties the harness does not check.
#include "layers/ops/bilinear_pool.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "op_harness.h"
#include "reference/graph_ref.h"
#include "test_support.h"

namespace vkp::test {
namespace {

std::string options_label(const BilinearPoolOptions& o) {
  return std::string(o.signed_sqrt ? "_sqrt" : "") + (o.l2_normalize ? "_l2" : "") +
         (o.signed_sqrt || o.l2_normalize ? "" : "_mean");
}

// Two maps a [B, C, H, W], b [B, D, H, W]; with d = 0 one map pooled with itself.
OpCase pool_case(Shape a, int64_t d, BilinearPoolOptions o = {}, double lo = -1.0, double hi = 1.0) {
  OpCase c;
  bool single = d == 0;
  c.name = "bilinear_pool/" + shape_str(a) + (single ? "" : "_D" + std::to_string(d)) + options_label(o) +
           (lo >= 0 ? "_positive" : "");
  c.input_shapes = {a};
  if (!single) c.input_shapes.push_back({a[0], d, a[2], a[3]});
  c.build = [=](Graph&, const std::vector<Tensor>& in) {
    return single ? bilinear_pool(in[0], o) : bilinear_pool(in[0], in[1], o);
  };
  int64_t batch = a[0], ch = a[1], hw = a[2] * a[3], dd = single ? ch : d;
  c.reference = [=](const std::vector<Values>& in) {
    return ref::bilinear_pool(in[0], single ? in[0] : in[1], batch, ch, dd, hw, o.signed_sqrt, o.l2_normalize, o.eps);
  };
  c.lo = lo;
  c.hi = hi;
  return c;
}

VKPOSE_OP_CASES(bilinear_pool) {
  BilinearPoolOptions sqrt_only{.signed_sqrt = true, .l2_normalize = false};
  BilinearPoolOptions l2_only{.signed_sqrt = false, .l2_normalize = true};
  BilinearPoolOptions mean_only{.signed_sqrt = false, .l2_normalize = false};
  // One channel at one location: the output is 1 whatever the value, so there is no gradient to check.
  OpCase one_value = pool_case({1, 1, 1, 1}, 0, {}, 0.2, 1.0);
  one_value.check_grad = false;
  return {
      pool_case({2, 5, 3, 4}, 0),
      pool_case({2, 3, 5, 7}, 4),
      pool_case({1, 6, 2, 3}, 0),
      one_value,
      pool_case({2, 3, 3, 3}, 5, sqrt_only),
      pool_case({2, 3, 3, 3}, 5, l2_only),
      pool_case({2, 3, 3, 3}, 5, mean_only),
      // 33 x 34 = 1122 values per sample: two partial-sum chunks; non-negative features as after a ReLU.
      pool_case({2, 33, 2, 2}, 34, {}, 0.0, 1.0),
  };
}

// Each sample's output has unit norm, and scaling the features does not change it: the mean outer product scales by
// s^2, its signed square root by |s|, which the normalization removes (up to eps).
TEST(bilinear_pool, UnitNormAndScaleInvariance) {
  Shape s = {3, 4, 5, 3};
  std::vector<float> x = random_floats(size_t(numel(s)), 7, 0.0, 1.0), x10 = x;
  for (float& v : x10) v *= 10.0f;
  Graph g(device(), Graph::Mode::Eager);
  std::vector<float> y = g.read(bilinear_pool(g.constant("x", s, x)));
  std::vector<float> y10 = g.read(bilinear_pool(g.constant("x10", s, x10)));
  ASSERT_EQ(y.size(), size_t(3 * 16));
  for (int64_t b = 0; b < 3; ++b) {
    double sq = 0;
    for (int64_t e = 0; e < 16; ++e) sq += double(y[size_t(b * 16 + e)]) * y[size_t(b * 16 + e)];
    EXPECT_NEAR(sq, 1.0, 1e-5) << "sample " << b;
  }
  for (size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], y10[i], 1e-5) << i;
}

TEST(bilinear_pool, ArgumentErrorsNameTheTensors) {
  Graph g(device(), Graph::Mode::Eager);
  auto zeros = [&](const std::string& name, const Shape& s) {
    return g.constant(name, s, std::vector<float>(size_t(numel(s)), 0.0f));
  };
  expect_error([&] { bilinear_pool(zeros("flat", {2, 3, 4})); }, {"bilinear_pool", "'flat'", "[B, C, H, W]"});
  expect_error(
      [&] {
        bilinear_pool(zeros("a", {2, 3, 4, 4}), zeros("b", {2, 3, 4, 5}));
      },
      {"bilinear_pool", "'a'", "'b'", "[2, 3, 4, 5]", "locations"});
  expect_error([&] { bilinear_pool(zeros("a", {2, 3, 4, 4}), {.eps = -1.0f}); }, {"bilinear_pool", "eps"});
}

}  // namespace
}  // namespace vkp::test
