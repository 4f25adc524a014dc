// Softmax and log-softmax through the op harness, plus stability for inputs whose exponentials overflow.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "layers/ops/softmax.h"
#include "op_harness.h"
#include "test_support.h"

namespace vkp::test {
namespace {

Values softmax_ref(const Values& x, int64_t cols, bool log) {
  Values y(x.size());
  for (size_t base = 0; base < x.size(); base += size_t(cols)) {
    double m = *std::max_element(x.begin() + long(base), x.begin() + long(base) + cols);
    double s = 0;
    for (int64_t c = 0; c < cols; ++c) s += std::exp(x[base + size_t(c)] - m);
    for (int64_t c = 0; c < cols; ++c) {
      double d = x[base + size_t(c)] - m;
      y[base + size_t(c)] = log ? d - std::log(s) : std::exp(d) / s;
    }
  }
  return y;
}

OpCase softmax_case(Shape s, bool log) {
  OpCase c;
  c.name = std::string(log ? "log_softmax/" : "softmax/") + shape_str(s);
  c.input_shapes = {s};
  c.build = [log](Graph&, const std::vector<Tensor>& x) { return log ? log_softmax(x[0]) : softmax(x[0]); };
  int64_t cols = s.back();
  c.reference = [cols, log](const std::vector<Values>& x) { return softmax_ref(x[0], cols, log); };
  c.lo = -4.0;
  c.hi = 4.0;
  return c;
}

VKPOSE_OP_CASES(softmax) {
  std::vector<OpCase> cases;
  // Over one class the softmax is 1 and the log-softmax 0 whatever the input: no gradient to check, and nothing
  // at all for the log-softmax, so rows of one class are the softmax's forward only.
  for (Shape s : std::vector<Shape>{{1}, {1, 1}}) {
    cases.push_back(softmax_case(s, false));
    cases.back().check_grad = false;
  }
  for (Shape s : std::vector<Shape>{{5, 7}, {3, 4, 129}, {2, 1000}}) {
    cases.push_back(softmax_case(s, false));
    cases.push_back(softmax_case(s, true));
  }
  return cases;
}

// exp(1000) overflows float32: only a max-subtracted kernel gets these right.
TEST(softmax, LargeInputsAreStable) {
  Graph g(device(), Graph::Mode::Eager);
  std::vector<float> x = {1000.0f, 1001.0f, 999.0f, -1000.0f, -1001.0f, -999.0f};
  Tensor t = g.constant("x", {2, 3}, x);
  std::vector<float> y = g.read(softmax(t));
  std::vector<float> ly = g.read(log_softmax(t));
  Values want = softmax_ref(to_double(x), 3, false), want_log = softmax_ref(to_double(x), 3, true);
  for (size_t i = 0; i < x.size(); ++i) {
    EXPECT_NEAR(y[i], want[i], 1e-6) << i;
    EXPECT_NEAR(ly[i], want_log[i], 1e-5) << i;
  }
}

}  // namespace
}  // namespace vkp::test
