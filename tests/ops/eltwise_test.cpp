// Elementwise and reduction ops through the op harness (forward vs float64, backward vs finite differences).
#include <gtest/gtest.h>

#include <cmath>

#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "op_harness.h"
#include "reference/tensor_ref.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

OpCase binary_case(const char* op, Shape a, Shape b, Tensor (*fn)(Tensor, Tensor), double (*f)(double, double)) {
  OpCase c;
  c.name = std::string(op) + "/" + shape_str(a) + "x" + shape_str(b);
  c.input_shapes = {a, b};
  c.build = [fn](Graph&, const std::vector<Tensor>& x) { return fn(x[0], x[1]); };
  c.reference = [a, b, f](const std::vector<Values>& x) { return ref::binary(x[0], a, x[1], b, f); };
  return c;
}

OpCase unary_case(const char* op, Shape s, std::function<Tensor(Tensor)> fn, std::function<double(double)> f) {
  OpCase c;
  c.name = std::string(op) + "/" + shape_str(s);
  c.input_shapes = {s};
  c.build = [fn](Graph&, const std::vector<Tensor>& x) { return fn(x[0]); };
  c.reference = [f](const std::vector<Values>& x) {
    Values y(x[0].size());
    for (size_t i = 0; i < y.size(); ++i) y[i] = f(x[0][i]);
    return y;
  };
  c.lo = -3.0;
  c.hi = 3.0;
  // Keep inputs off the kink at 0 so central differences are meaningful for relu/elu.
  c.adjust_input = [](int, std::vector<float>& v) {
    for (float& x : v)
      if (std::abs(x) < 1e-2f) x += 0.05f;
  };
  return c;
}

OpCase reduce_case(const char* op, Shape s, std::vector<int> axes, bool keepdim, bool average) {
  OpCase c;
  c.name = std::string(op) + "/" + shape_str(s) + "_axes" + std::to_string(axes.size()) + (axes.empty() ? "all" : "") +
           (axes.empty() ? "" : std::to_string(axes[0])) + (keepdim ? "_keep" : "");
  c.input_shapes = {s};
  c.build = [axes, keepdim, average](Graph&, const std::vector<Tensor>& x) {
    return average ? mean(x[0], axes, keepdim) : sum(x[0], axes, keepdim);
  };
  c.reference = [s, axes, average](const std::vector<Values>& x) {
    std::vector<int> ax = axes;
    if (ax.empty())
      for (int d = 0; d < int(s.size()); ++d) ax.push_back(d);
    for (int& a : ax) a = a < 0 ? a + int(s.size()) : a;
    int64_t count = 1;
    for (int a : ax) count *= s[size_t(a)];
    return ref::sum_axes(x[0], s, ax, average ? 1.0 / double(count) : 1.0);
  };
  return c;
}

double gelu_ref(double x) { return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0))); }

VKPOSE_OP_CASES(eltwise) {
  std::vector<OpCase> cases;
  auto add_f = [](double a, double b) { return a + b; };
  auto sub_f = [](double a, double b) { return a - b; };
  auto mul_f = [](double a, double b) { return a * b; };
  auto div_f = [](double a, double b) { return a / b; };
  for (auto [a, b] : std::vector<std::pair<Shape, Shape>>{
           {{1}, {1}}, {{37}, {37}}, {{3, 17}, {17}}, {{5, 1, 7}, {1, 3, 1}}, {{2, 3, 5, 7}, {3, 1, 1}}, {{13, 1}, {1, 11}},
           // Counts that are multiples of 8 take the CPU kernels' 8-per-invocation path (BLOCK8), over one and
           // over two workgroups, the second mostly spare.
           {{5, 8, 13}, {5, 8, 13}}, {{2056}, {2056}}}) {
    cases.push_back(binary_case("add", a, b, add, add_f));
    cases.push_back(binary_case("sub", a, b, sub, sub_f));
    cases.push_back(binary_case("mul", a, b, mul, mul_f));
    auto d = binary_case("div", a, b, div, div_f);
    d.adjust_input = [](int i, std::vector<float>& v) {
      if (i == 1)
        for (float& x : v) x = x < 0 ? x - 0.5f : x + 0.5f;  // |b| >= 0.5
    };
    cases.push_back(d);
  }
  for (Shape s : std::vector<Shape>{{1}, {257}, {3, 5, 7}, {5, 8, 13}, {2056}}) {
    cases.push_back(unary_case("relu", s, [](Tensor x) { return relu(x); }, [](double x) { return x > 0 ? x : 0; }));
    // A single negative value would make the output and its gradient zero.
    if (s == Shape{1})
      cases.back().adjust_input = [](int, std::vector<float>& v) { v[0] = std::abs(v[0]) + 0.05f; };
    cases.push_back(unary_case("elu", s, [](Tensor x) { return elu(x, 0.7f); },
                               [](double x) { return x > 0 ? x : 0.7 * (std::exp(x) - 1); }));
    cases.push_back(unary_case("gelu", s, [](Tensor x) { return gelu(x); }, gelu_ref));
    cases.push_back(unary_case("sigmoid", s, [](Tensor x) { return sigmoid(x); },
                               [](double x) { return 1 / (1 + std::exp(-x)); }));
    cases.push_back(unary_case("tanh", s, [](Tensor x) { return vkp::tanh(x); }, [](double x) { return std::tanh(x); }));
    cases.push_back(unary_case("scale", s, [](Tensor x) { return scale(x, -1.5f, 0.25f); },
                               [](double x) { return -1.5 * x + 0.25; }));
  }
  // x used twice: its gradient sums two contributions (the runtime's accumulate kernel, BLOCK8 at 520).
  for (Shape s : std::vector<Shape>{{37}, {5, 8, 13}}) {
    OpCase c;
    c.name = "mul_self/" + shape_str(s);
    c.input_shapes = {s};
    c.build = [](Graph&, const std::vector<Tensor>& x) { return mul(x[0], x[0]); };
    c.reference = [](const std::vector<Values>& x) {
      Values y(x[0].size());
      for (size_t i = 0; i < y.size(); ++i) y[i] = x[0][i] * x[0][i];
      return y;
    };
    cases.push_back(c);
  }
  cases.push_back(reduce_case("sum", {1}, {}, false, false));
  cases.push_back(reduce_case("sum", {7, 13}, {1}, false, false));
  cases.push_back(reduce_case("sum", {7, 13}, {0}, true, false));
  cases.push_back(reduce_case("sum", {3, 5, 7}, {}, false, false));
  cases.push_back(reduce_case("sum", {3, 5, 7, 2}, {0, 2}, true, false));
  cases.push_back(reduce_case("sum", {2, 311}, {-1}, false, false));
  cases.push_back(reduce_case("mean", {5, 3, 11}, {1}, false, true));
  cases.push_back(reduce_case("mean", {4, 9}, {}, false, true));
  cases.push_back(reduce_case("mean", {2, 3, 97}, {0, 1, 2}, true, true));
  // A mean over everything of 520 elements: its backward fills them from one value in blocks of eight.
  cases.push_back(reduce_case("mean", {5, 8, 13}, {}, false, true));
  // expand: from one element (a fill; blocks of eight at 520) and the general broadcast.
  for (auto [from, to] : std::vector<std::pair<Shape, Shape>>{{{1}, {3, 5, 7}}, {{1}, {5, 8, 13}}, {{3, 1, 7}, {2, 3, 5, 7}}}) {
    OpCase c;
    c.name = "expand/" + shape_str(from) + "to" + shape_str(to);
    c.input_shapes = {from};
    c.build = [to](Graph&, const std::vector<Tensor>& x) { return expand(x[0], to); };
    c.reference = [from, to](const std::vector<Values>& x) {
      return ref::binary(x[0], from, Values(size_t(numel(to)), 0.0), to, [](double a, double) { return a; });
    };
    cases.push_back(c);
  }
  return cases;
}

}  // namespace
}  // namespace vkp::test

namespace vkp::test {
namespace {

// More than 65535 workgroups of 256: grid_1d folds them into two rows, and the kernels' linear index must
// reach every element of the second row too (it once repeated the first row's, leaving the rest unwritten).
TEST(Eltwise, OneDimensionalKernelsReachEveryElementPastOneGridRow) {
  Graph g(device(), Graph::Mode::Capture);
  const int64_t n = 65535 * 256 + 777;
  Tensor x = g.input("x", {n});
  Tensor y = scale(x, 2.0f, 1.0f);
  g.retain(y);
  CompiledStep step = g.compile();
  std::vector<float> v(static_cast<size_t>(n));
  for (size_t i = 0; i < v.size(); ++i) v[i] = float(i % 1021);
  step.upload(x, v);
  step.run();
  std::vector<float> out = step.read(y);
  size_t wrong = 0, first = 0;
  for (size_t i = 0; i < v.size(); ++i)
    if (out[i] != 2.0f * v[i] + 1.0f && wrong++ == 0) first = i;
  EXPECT_EQ(wrong, 0u) << "first wrong element " << first << " of " << n;
}

}  // namespace
}  // namespace vkp::test
