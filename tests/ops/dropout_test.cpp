// Dropout: mask statistics, scaling, the backward's mask, evaluation mode, and replay across compiled runs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "layers/ops/dropout.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

using Mask = std::vector<bool>;

// Inputs away from zero, so a zero output means a dropped element.
std::vector<float> nonzero_inputs(size_t n, uint64_t seed) { return random_floats(n, seed, 0.5, 1.5); }

Mask kept(const std::vector<float>& y) {
  Mask m(y.size());
  for (size_t i = 0; i < y.size(); ++i) m[i] = y[i] != 0.0f;
  return m;
}

// The output is x / (1 - p) where kept, and the gradient of sum(y) is exactly the kernel's scale there and 0
// elsewhere: the backward recomputed the forward's mask.
void expect_consistent(const std::vector<float>& x, const std::vector<float>& y, const std::vector<float>& grad,
                       float p) {
  const float scale = float(1.0 / (1.0 - double(p)));
  for (size_t i = 0; i < y.size(); ++i) {
    if (y[i] == 0.0f) {
      ASSERT_EQ(grad[i], 0.0f) << "element " << i << " dropped in the forward but not in the backward";
    } else {
      double want = double(x[i]) / (1.0 - double(p));
      ASSERT_NEAR(y[i], want, 1e-6 * want) << "element " << i;
      ASSERT_EQ(grad[i], scale) << "element " << i << " kept in the forward but not in the backward";
    }
  }
}

TEST(Dropout, EagerDropsFractionPAndScalesTheRest) {
  const size_t n = 100000;
  for (float p : {0.1f, 0.3f, 0.5f, 0.9f}) {
    Graph g(device(), Graph::Mode::Eager);
    g.seed = 1234;
    std::vector<float> xv = nonzero_inputs(n, 3);
    Tensor x = g.constant("x", {int64_t(n)}, xv, true);
    Tensor y = dropout(x, p);
    g.backward_from(y, g.constant("dy", y.shape(), std::vector<float>(n, 1.0f)));
    std::vector<float> yv = g.read(y);
    std::vector<float> grad = g.read(g.grad(x));
    Mask m = kept(yv);
    // Binomial standard deviation sqrt(p (1 - p) / n) <= 0.0016: 0.01 is over six of them.
    double zeros = double(std::count(m.begin(), m.end(), false)) / double(n);
    EXPECT_NEAR(zeros, p, 0.01) << "p = " << p;
    // Also per half, so a mask that is not spread over the indices would show.
    double first = double(std::count(m.begin(), m.begin() + n / 2, false)) / double(n / 2);
    EXPECT_NEAR(first, p, 0.015) << "p = " << p;
    expect_consistent(xv, yv, grad, p);
  }
}

TEST(Dropout, IdentityWhenNotTrainingOrPZero) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {64}, nonzero_inputs(64, 4), true);
  EXPECT_EQ(dropout(x, 0.0f), x);
  g.training = false;
  EXPECT_EQ(dropout(x, 0.5f), x);
  EXPECT_TRUE(g.nodes().empty());
}

TEST(Dropout, RejectsPOutsideZeroToOne) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {2, 3}, std::vector<float>(6, 1.0f));
  for (float p : {1.0f, -0.1f, 1.5f, std::numeric_limits<float>::quiet_NaN()}) {
    try {
      dropout(x, p);
      FAIL() << "p = " << p << " accepted";
    } catch (const Error& e) {
      std::string msg = e.what();
      EXPECT_EQ(msg.rfind("dropout: p = ", 0), 0u) << msg;
      EXPECT_NE(msg.find("for 'x' of shape [2, 3] must be in [0, 1)"), std::string::npos) << msg;
    }
  }
  g.training = false;  // checked in evaluation graphs too, so a bad p does not wait for training to show
  EXPECT_THROW(dropout(x, 1.0f), Error);
}

TEST(Dropout, TwoOpsOfOneGraphDrawDifferentMasks) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {4096}, nonzero_inputs(4096, 5));
  EXPECT_NE(kept(g.read(dropout(x, 0.5f))), kept(g.read(dropout(x, 0.5f))));
}

// The masks of `runs` replays of one compiled step (forward and backward checked against each other each run).
std::vector<Mask> compiled_masks(uint64_t seed, int runs, float p) {
  const size_t n = 4096;
  Graph g(device(), Graph::Mode::Capture);
  g.seed = seed;
  std::vector<float> xv = nonzero_inputs(n, 6);
  Tensor x = g.constant("x", {int64_t(n)}, xv, true);
  Tensor y = dropout(x, p);
  g.backward_from(y, g.constant("dy", y.shape(), std::vector<float>(n, 1.0f)));
  Tensor gx = g.grad(x);
  g.retain(y);
  g.retain(gx);
  CompiledStep step = g.compile();
  std::vector<Mask> masks;
  for (int r = 0; r < runs; ++r) {
    step.run();
    std::vector<float> yv = step.read(y);
    expect_consistent(xv, yv, step.read(gx), p);
    masks.push_back(kept(yv));
  }
  return masks;
}

TEST(Dropout, CompiledStepRedrawsEachRunAndTheSeedReplaysTheSequence) {
  const float p = 0.25f;
  std::vector<Mask> a = compiled_masks(42, 3, p);
  EXPECT_NE(a[0], a[1]);
  EXPECT_NE(a[1], a[2]);
  EXPECT_NE(a[0], a[2]);
  EXPECT_EQ(compiled_masks(42, 3, p), a) << "a fresh graph with the same seed must replay the same masks";
  EXPECT_NE(compiled_masks(43, 1, p)[0], a[0]) << "another seed must draw another mask";
  // An eager graph sits at step 0: the same seed gives the first replay's mask.
  Graph eager(device(), Graph::Mode::Eager);
  eager.seed = 42;
  Tensor x = eager.constant("x", {4096}, nonzero_inputs(4096, 6));
  EXPECT_EQ(kept(eager.read(dropout(x, p))), a[0]);
}

}  // namespace
}  // namespace vkp::test
