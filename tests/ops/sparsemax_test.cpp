// Sparsemax through the op harness (rows of length 1 to 129, ties in forward-only cases), plus properties the
// harness does not check: exact zeros, stability for large inputs, and the closed forms at ties.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "layers/ops/sparsemax.h"
#include "op_harness.h"
#include "reference/attention_ref.h"
#include "test_support.h"

namespace vkp::test {
namespace {

OpCase sparsemax_case(Shape s, double lo, double hi) {
  OpCase c;
  c.name = "sparsemax/" + shape_str(s) + (hi > 1.0 ? "_wide" : "");
  c.input_shapes = {s};
  c.build = [](Graph&, const std::vector<Tensor>& x) { return sparsemax(x[0]); };
  int64_t cols = s.back();
  c.reference = [cols](const std::vector<Values>& x) { return ref::sparsemax(x[0], cols); };
  c.lo = lo;
  c.hi = hi;
  return c;
}

// Values rounded to a grid of `levels` per unit, so most rows hold ties (also at the maximum and at tau).
// Forward only: the gradient jumps at a tie, where central differences mean nothing.
OpCase sparsemax_ties_case(Shape s, double levels) {
  OpCase c = sparsemax_case(s, -1.0, 1.0);
  c.name = "sparsemax/ties_" + shape_str(s);
  c.adjust_input = [levels](int, std::vector<float>& v) {
    for (float& x : v) x = float(std::round(double(x) * levels) / levels);
  };
  c.check_grad = false;
  return c;
}

VKPOSE_OP_CASES(sparsemax) {
  std::vector<OpCase> cases;
  for (Shape s : std::vector<Shape>{{1}, {4, 1}, {3, 2}, {5, 7}, {2, 3, 129}}) {
    cases.push_back(sparsemax_case(s, -1, 1));
    // A row of one is 1 whatever its value: no gradient to check.
    if (s.back() == 1) cases.back().check_grad = false;
  }
  // A wider spread: supports of a few elements.
  cases.push_back(sparsemax_case({6, 7}, -3.0, 3.0));
  cases.push_back(sparsemax_case({3, 129}, -4.0, 4.0));
  cases.push_back(sparsemax_ties_case({8, 2}, 2.0));
  cases.push_back(sparsemax_ties_case({6, 7}, 4.0));
  cases.push_back(sparsemax_ties_case({4, 129}, 2.0));
  return cases;
}

std::vector<float> run_sparsemax(const Shape& s, const std::vector<float>& z) {
  Graph g(device(), Graph::Mode::Eager);
  return g.read(sparsemax(g.constant("z", s, z)));
}

TEST(sparsemax, RowsSumToOneWithExactZeros) {
  std::vector<float> z = random_floats(4 * 300, 5, -3.0, 3.0);
  std::vector<float> p = run_sparsemax({4, 300}, z);
  for (size_t r = 0; r < 4; ++r) {
    double sum = 0;
    int zeros = 0;
    for (size_t c = 0; c < 300; ++c) {
      float v = p[r * 300 + c];
      EXPECT_GE(v, 0.0f);
      sum += v;
      zeros += v == 0.0f;
    }
    EXPECT_NEAR(sum, 1.0, 1e-5) << "row " << r;
    EXPECT_GT(zeros, 250) << "row " << r << " is not sparse";
  }
}

// Ties at the top: k equal maxima far above the rest share the mass; a constant row is uniform.
TEST(sparsemax, TiedMaximaShareTheMass) {
  std::vector<float> z = {2.0f, 0.0f, 2.0f, 2.0f, -1.0f, 0.0f,   // three tied maxima: 1/3 each
                          0.5f, 0.5f, 0.5f, 0.5f, 0.5f,  0.5f};  // constant: 1/6 each
  std::vector<float> p = run_sparsemax({2, 6}, z);
  std::vector<float> want = {1 / 3.f, 0, 1 / 3.f, 1 / 3.f, 0, 0, 1 / 6.f, 1 / 6.f, 1 / 6.f, 1 / 6.f, 1 / 6.f, 1 / 6.f};
  for (size_t i = 0; i < p.size(); ++i) EXPECT_NEAR(p[i], want[i], 1e-6) << i;
}

// The row max is subtracted first: values near 1e4 keep float precision in z - tau.
TEST(sparsemax, LargeInputsAreStable) {
  std::vector<float> z = {10000.0f, 10000.5f, 9999.0f, -10000.0f, -9999.75f, -10001.0f};
  std::vector<float> p = run_sparsemax({2, 3}, z);
  Values want = ref::sparsemax(to_double(z), 3);
  for (size_t i = 0; i < p.size(); ++i) EXPECT_NEAR(p[i], want[i], 1e-6) << i;
}

}  // namespace
}  // namespace vkp::test
