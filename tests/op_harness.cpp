#include "op_harness.h"

#include <gtest/gtest.h>

#include <cmath>

#include "runtime/graph.h"
#include "test_support.h"

namespace vkp::test {

namespace {
std::vector<OpCase>& registry() {
  static std::vector<OpCase> cases;
  return cases;
}
}  // namespace

bool register_op_cases(const std::vector<OpCase>& cases) {
  for (const auto& c : cases) registry().push_back(c);
  return true;
}

const std::vector<OpCase>& op_cases() { return registry(); }

namespace {

std::vector<std::vector<float>> make_inputs(const OpCase& c, uint64_t seed) {
  std::vector<std::vector<float>> inputs;
  for (size_t i = 0; i < c.input_shapes.size(); ++i) {
    auto v = random_floats(size_t(numel(c.input_shapes[i])), seed * 131 + i, c.lo, c.hi);
    if (c.adjust_input) c.adjust_input(int(i), v);
    inputs.push_back(std::move(v));
  }
  return inputs;
}

double relative_error(double got, double want) { return std::abs(got - want) / (1.0 + std::abs(want)); }

class OpHarness : public testing::TestWithParam<size_t> {};
class OpGradient : public testing::TestWithParam<size_t> {};

// Cases with a gradient rule; forward-only cases (e.g. sparsemax at ties) are not instantiated for it.
std::vector<size_t> gradient_cases() {
  std::vector<size_t> out;
  for (size_t i = 0; i < op_cases().size(); ++i)
    if (op_cases()[i].check_grad) out.push_back(i);
  return out;
}

TEST_P(OpHarness, ForwardMatchesFloat64Reference) {
  const OpCase& c = op_cases()[GetParam()];
  auto inputs = make_inputs(c, 1);
  Graph g(device(), Graph::Mode::Eager);
  std::vector<Tensor> tensors;
  for (size_t i = 0; i < inputs.size(); ++i)
    tensors.push_back(g.constant("x" + std::to_string(i), c.input_shapes[i], inputs[i]));
  Tensor y = c.build(g, tensors);
  std::vector<float> got = g.read(y);
  std::vector<Values> ref_inputs;
  for (auto& v : inputs) ref_inputs.push_back(to_double(v));
  Values want = c.reference(ref_inputs);
  ASSERT_EQ(got.size(), want.size()) << "output size";
  double worst = 0;
  size_t worst_at = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    ASSERT_TRUE(std::isfinite(got[i])) << "non-finite output at " << i;
    double e = relative_error(got[i], want[i]);
    if (e > worst) worst = e, worst_at = i;
  }
  EXPECT_LE(worst, c.forward_tolerance) << "at element " << worst_at << ": got " << got[worst_at] << " want "
                                        << want[worst_at];
}

// d/dx of sum(y * w) for a fixed random w: the device's backward against central differences of the
// float64 reference.
TEST_P(OpGradient, GradientMatchesFiniteDifferences) {
  const OpCase& c = op_cases()[GetParam()];
  auto inputs = make_inputs(c, 2);
  Graph g(device(), Graph::Mode::Eager);
  std::vector<Tensor> tensors;
  for (size_t i = 0; i < inputs.size(); ++i) {
    bool differentiable = std::find(c.no_grad.begin(), c.no_grad.end(), int(i)) == c.no_grad.end();
    tensors.push_back(g.constant("x" + std::to_string(i), c.input_shapes[i], inputs[i], differentiable));
  }
  Tensor y = c.build(g, tensors);
  std::vector<float> w = random_floats(size_t(y.numel()), 77, -1.0, 1.0);
  g.backward_from(y, g.constant("dy", y.shape(), w));

  std::vector<Values> ref_inputs;
  for (auto& v : inputs) ref_inputs.push_back(to_double(v));
  auto objective = [&](const std::vector<Values>& x) {
    Values out = c.reference(x);
    double s = 0;
    for (size_t i = 0; i < out.size(); ++i) s += out[i] * double(w[i]);
    return s;
  };
  for (size_t k = 0; k < inputs.size(); ++k) {
    if (std::find(c.no_grad.begin(), c.no_grad.end(), int(k)) != c.no_grad.end()) continue;
    Tensor gk = g.grad(tensors[k]);
    ASSERT_TRUE(gk.valid()) << "input " << k << " got no gradient";
    std::vector<float> got = g.read(gk);
    double worst = 0;
    size_t worst_at = 0;
    double worst_want = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      std::vector<Values> plus = ref_inputs, minus = ref_inputs;
      plus[k][i] += c.fd_step;
      minus[k][i] -= c.fd_step;
      double want = (objective(plus) - objective(minus)) / (2 * c.fd_step);
      double e = relative_error(got[i], want);
      if (e > worst) worst = e, worst_at = i, worst_want = want;
    }
    EXPECT_LE(worst, c.grad_tolerance) << "input " << k << " element " << worst_at << ": got " << got[worst_at]
                                       << " want " << worst_want;
  }
}

std::string case_name(const testing::TestParamInfo<size_t>& info) {
  std::string n = op_cases()[info.param].name;
  for (char& ch : n)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return n;
}

INSTANTIATE_TEST_SUITE_P(Ops, OpHarness, testing::Range<size_t>(0, op_cases().size()), case_name);
INSTANTIATE_TEST_SUITE_P(Ops, OpGradient, testing::ValuesIn(gradient_cases()), case_name);

}  // namespace
}  // namespace vkp::test
