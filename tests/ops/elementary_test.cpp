// sqrt_eps and acos_clamped through the op harness (odd shapes, away from the clamp and the root's kink), plus the
// clamped acos's finite gradient at |x| = 1.
#include <gtest/gtest.h>

#include <cmath>

#include "layers/ops/elementary.h"
#include "op_harness.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

VKPOSE_OP_CASES(elementary) {
  OpCase root;
  root.name = "sqrt_eps/7x5";
  root.input_shapes = {{7, 5}};
  root.lo = 0.05, root.hi = 2.0;
  root.build = [](Graph&, const std::vector<Tensor>& x) { return sqrt_eps(x[0], 1e-6f); };
  root.reference = [](const std::vector<Values>& in) {
    Values y(in[0].size());
    for (size_t i = 0; i < y.size(); ++i) y[i] = std::sqrt(in[0][i] + 1e-6);
    return y;
  };
  OpCase arc;
  arc.name = "acos_clamped/3x11";
  arc.input_shapes = {{3, 11}};
  arc.lo = -0.95, arc.hi = 0.95;
  arc.build = [](Graph&, const std::vector<Tensor>& x) { return acos_clamped(x[0]); };
  arc.reference = [](const std::vector<Values>& in) {
    Values y(in[0].size());
    for (size_t i = 0; i < y.size(); ++i) y[i] = std::acos(in[0][i]);
    return y;
  };
  return {root, arc};
}

TEST(Elementary, AcosClampKeepsTheGradientFiniteAtOne) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {3}, {1.0f, -1.0f, 0.5f}, true);
  Tensor y = acos_clamped(x, 1e-6f);
  g.backward_from(y, g.constant("gy", {3}, {1.0f, 1.0f, 1.0f}));
  std::vector<float> v = g.read(y), gx = g.read(g.grad(x));
  EXPECT_NEAR(v[0], 0.0, 2e-3);
  EXPECT_NEAR(v[1], M_PI, 2e-3);
  EXPECT_EQ(gx[0], 0.0f);
  EXPECT_EQ(gx[1], 0.0f);
  EXPECT_NEAR(gx[2], -1.0 / std::sqrt(0.75), 1e-5);
  expect_error([&] { acos_clamped(x, 1.5f); }, {"acos_clamped", "eps"});
}

}  // namespace
}  // namespace vkp::test
