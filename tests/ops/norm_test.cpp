// Layer norm through the op harness (with and without the affine parameters), plus its argument errors.
#include <gtest/gtest.h>

#include <cmath>

#include "layers/ops/norm.h"
#include "op_harness.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

constexpr double kEps = 1e-5;

// Inputs are x, then gamma if has_gamma, then beta if has_beta.
Values layer_norm_ref(const std::vector<Values>& in, int64_t cols, bool has_gamma, bool has_beta) {
  const Values& x = in[0];
  const Values* gamma = has_gamma ? &in[1] : nullptr;
  const Values* beta = has_beta ? &in[has_gamma ? 2 : 1] : nullptr;
  Values y(x.size());
  for (size_t base = 0; base < x.size(); base += size_t(cols)) {
    double mean = 0, var = 0;
    for (int64_t c = 0; c < cols; ++c) mean += x[base + size_t(c)];
    mean /= double(cols);
    for (int64_t c = 0; c < cols; ++c) var += (x[base + size_t(c)] - mean) * (x[base + size_t(c)] - mean);
    var /= double(cols);
    double rstd = 1.0 / std::sqrt(var + kEps);
    for (int64_t c = 0; c < cols; ++c) {
      double v = (x[base + size_t(c)] - mean) * rstd;
      if (gamma) v *= (*gamma)[size_t(c)];
      if (beta) v += (*beta)[size_t(c)];
      y[base + size_t(c)] = v;
    }
  }
  return y;
}

OpCase layer_norm_case(Shape s, bool has_gamma, bool has_beta) {
  OpCase c;
  int64_t cols = s.back();
  c.name = "layer_norm/" + shape_str(s) + (has_gamma ? "_gamma" : "") + (has_beta ? "_beta" : "");
  c.input_shapes = {s};
  if (has_gamma) c.input_shapes.push_back({cols});
  if (has_beta) c.input_shapes.push_back({cols});
  c.build = [has_gamma, has_beta](Graph&, const std::vector<Tensor>& x) {
    Tensor gamma = has_gamma ? x[1] : Tensor();
    Tensor beta = has_beta ? x[has_gamma ? 2 : 1] : Tensor();
    return layer_norm(x[0], gamma, beta, float(kEps));
  };
  c.reference = [cols, has_gamma, has_beta](const std::vector<Values>& x) {
    return layer_norm_ref(x, cols, has_gamma, has_beta);
  };
  return c;
}

VKPOSE_OP_CASES(norm) {
  std::vector<OpCase> cases;
  // Over one column x - mean is 0 and the output is beta whatever x and gamma: their gradients are zero, so only
  // beta's is checked, and without the affine parameters the output is zero too (no such case).
  for (Shape s : std::vector<Shape>{{1}, {1, 1}}) {
    cases.push_back(layer_norm_case(s, true, true));
    cases.back().no_grad = {0, 1};
  }
  for (Shape s : std::vector<Shape>{{5, 7}, {3, 4, 129}, {2, 1000}}) {
    cases.push_back(layer_norm_case(s, true, true));
    cases.push_back(layer_norm_case(s, false, false));
  }
  cases.push_back(layer_norm_case({5, 7}, true, false));
  cases.push_back(layer_norm_case({5, 7}, false, true));
  // Many rows, few columns: the column reduction for dgamma / dbeta runs long.
  cases.push_back(layer_norm_case({300, 3}, true, true));
  return cases;
}

// A row far from zero with a small spread: the shifted one-pass variance must not cancel.
TEST(norm, OffsetRowsKeepTheirVariance) {
  Graph g(device(), Graph::Mode::Eager);
  std::vector<float> x(64);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 1000.0f + 0.01f * float(i % 8);
  std::vector<float> y = g.read(layer_norm(g.constant("x", {4, 16}, x), Tensor(), Tensor()));
  Values want = layer_norm_ref({to_double(x)}, 16, false, false);
  for (size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], want[i], 2e-3) << i;
}

TEST(norm, AffineShapeMismatchNamesTheShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {2, 5}, std::vector<float>(10, 0.0f));
  Tensor gamma = g.constant("gamma", {4}, std::vector<float>(4, 1.0f));
  Tensor beta = g.constant("beta", {5, 1}, std::vector<float>(5, 0.0f));
  for (auto [what, call] : std::vector<std::pair<std::string, std::function<void()>>>{
           {"gamma 'gamma' has shape [4]", [&] { layer_norm(x, gamma, Tensor()); }},
           {"beta 'beta' has shape [5, 1]", [&] { layer_norm(x, Tensor(), beta); }}}) {
    try {
      call();
      ADD_FAILURE() << "no error for " << what;
    } catch (const Error& e) {
      std::string msg = e.what();
      EXPECT_NE(msg.find("layer_norm"), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
      EXPECT_NE(msg.find("expected [5]"), std::string::npos) << msg;
      EXPECT_NE(msg.find("[2, 5]"), std::string::npos) << msg;
    }
  }
}

}  // namespace
}  // namespace vkp::test
