// Regression losses through the op harness (gradients to pred and target), plus the shape-mismatch errors.
#include <gtest/gtest.h>

#include <cmath>

#include "layers/ops/loss.h"
#include "layers/ops/norm.h"
#include "layers/ops/softmax.h"
#include "op_harness.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

enum class Kind { Mse, L1, SmoothL1 };

double loss_ref(Kind kind, double d, double beta) {
  double a = std::abs(d);
  switch (kind) {
    case Kind::Mse: return d * d;
    case Kind::L1: return a;
    case Kind::SmoothL1: return a < beta ? 0.5 * d * d / beta : a - 0.5 * beta;
  }
  return 0;
}

// Keeps |pred - target| in [0.1, 0.9] * kink or [1.1, 2.1] * kink, so central differences never straddle
// d = 0 (L1) or |d| = beta (smooth L1), and both sides of beta are covered: |pred| is drawn from
// [0.2, 0.8] * kink or [1.2, 2.0] * kink, and |target| stays within 0.1 * kink.
std::function<void(int, std::vector<float>&)> away_from_kinks(float kink) {
  return [kink](int input, std::vector<float>& v) {
    for (float& x : v) {
      float a = std::abs(x);
      float s = x < 0 ? -1.0f : 1.0f;
      if (input == 1) x = 0.1f * kink * x;
      else x = s * kink * (a < 0.5f ? 0.2f + 1.2f * a : 1.2f + 1.6f * (a - 0.5f));
    }
  };
}

OpCase loss_case(const char* op, Kind kind, Shape s, float beta = 1.0f) {
  OpCase c;
  c.name = std::string(op) + "/" + shape_str(s) + (kind == Kind::SmoothL1 ? "_beta" + std::to_string(beta) : "");
  c.input_shapes = {s, s};
  c.build = [kind, beta](Graph&, const std::vector<Tensor>& x) {
    switch (kind) {
      case Kind::Mse: return mse_loss(x[0], x[1]);
      case Kind::L1: return l1_loss(x[0], x[1]);
      case Kind::SmoothL1: break;
    }
    return smooth_l1_loss(x[0], x[1], beta);
  };
  c.reference = [kind, beta](const std::vector<Values>& x) {
    double total = 0;
    for (size_t i = 0; i < x[0].size(); ++i) total += loss_ref(kind, x[0][i] - x[1][i], beta);
    return Values{total / double(x[0].size())};
  };
  if (kind != Kind::Mse) c.adjust_input = away_from_kinks(kind == Kind::L1 ? 1.0f : beta);
  return c;
}

VKPOSE_OP_CASES(loss) {
  std::vector<OpCase> cases;
  // The last shape needs several partial sums, so the second summing pass runs too.
  for (Shape s : std::vector<Shape>{{1}, {7, 13}, {2, 3, 5}, {40, 129}}) {
    cases.push_back(loss_case("mse_loss", Kind::Mse, s));
    cases.push_back(loss_case("l1_loss", Kind::L1, s));
    cases.push_back(loss_case("smooth_l1_loss", Kind::SmoothL1, s, 1.0f));
    cases.push_back(loss_case("smooth_l1_loss", Kind::SmoothL1, s, 0.25f));
  }
  return cases;
}

TEST(loss, ShapeMismatchNamesTheOpAndBothShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor pred = g.constant("pred", {2, 3}, std::vector<float>(6, 0.0f));
  Tensor target = g.constant("target", {3, 2}, std::vector<float>(6, 0.0f));
  for (auto [op, fn] : std::vector<std::pair<std::string, std::function<Tensor(Tensor, Tensor)>>>{
           {"mse_loss", [](Tensor a, Tensor b) { return mse_loss(a, b); }},
           {"l1_loss", [](Tensor a, Tensor b) { return l1_loss(a, b); }},
           {"smooth_l1_loss", [](Tensor a, Tensor b) { return smooth_l1_loss(a, b); }}}) {
    try {
      fn(pred, target);
      ADD_FAILURE() << op << " accepted mismatched shapes";
    } catch (const Error& e) {
      std::string msg = e.what();
      EXPECT_EQ(msg.rfind(op + ":", 0), 0u) << msg;
      EXPECT_NE(msg.find("'pred' has shape [2, 3]"), std::string::npos) << msg;
      EXPECT_NE(msg.find("'target' has shape [3, 2]"), std::string::npos) << msg;
    }
  }
}

TEST(loss, SmoothL1RejectsNegativeBeta) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.constant("a", {3}, std::vector<float>(3, 0.0f));
  EXPECT_THROW(smooth_l1_loss(a, a, -1.0f), Error);
}

// The captured path: layer norm's saved row statistics must stay live from the forward to its backward.
TEST(loss, CompiledStepMatchesEager) {
  std::vector<float> x = random_floats(6 * 37, 3), gamma = random_floats(37, 4, 0.5, 1.5),
                     beta = random_floats(37, 5), target = random_floats(6 * 37, 6, 0.0, 0.1);
  struct Out {
    Tensor loss, dx, dgamma, dbeta;
  };
  auto build = [&](Graph& g) {
    Tensor tx = g.constant("x", {6, 37}, x, true), tg = g.constant("gamma", {37}, gamma, true);
    Tensor tb = g.constant("beta", {37}, beta, true), tt = g.constant("target", {6, 37}, target);
    Tensor loss = smooth_l1_loss(softmax(layer_norm(tx, tg, tb)), tt, 0.05f);
    g.backward(loss);
    Out o{loss, g.grad(tx), g.grad(tg), g.grad(tb)};
    for (Tensor t : {o.dx, o.dgamma, o.dbeta}) g.retain(t);
    return o;
  };
  Graph eager(device(), Graph::Mode::Eager);
  Out e = build(eager);
  Graph captured(device());
  Out c = build(captured);
  CompiledStep step = captured.compile();
  step.run();
  EXPECT_NEAR(step.read_scalar(c.loss), eager.read(e.loss)[0], 1e-6);
  for (auto [want, got] : {std::pair{e.dx, c.dx}, {e.dgamma, c.dgamma}, {e.dbeta, c.dbeta}}) {
    std::vector<float> w = eager.read(want), v = step.read(got);
    ASSERT_EQ(w.size(), v.size());
    for (size_t i = 0; i < w.size(); ++i) EXPECT_NEAR(v[i], w[i], 1e-6) << eager.info(want).name << " " << i;
  }
}

}  // namespace
}  // namespace vkp::test
