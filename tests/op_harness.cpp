#include "op_harness.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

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

// The error of a whole tensor, relative to its scale: max_i |got_i - want_i| / max_i |want_i|. A small-valued
// tensor (the gradient through a mean over many elements, a softmax over many classes) is held to the same
// relative precision as a large one; only a reference that is zero (max |want| <= zero_below, the reference's
// own rounding) is compared absolutely.
struct TensorError {
  double error = 0;   // the measure above
  size_t at = 0;      // the element where |got - want| is largest
  double scale = 0;   // max_i |want_i|
};

// A float64 forward reference this small is zero but for its rounding (inputs are of order 1).
constexpr double kForwardZero = 1e-12;

TensorError tensor_error(const std::vector<float>& got, const Values& want, double zero_below) {
  TensorError e;
  double worst = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    e.scale = std::max(e.scale, std::abs(want[i]));
    double d = std::abs(double(got[i]) - want[i]);
    if (!std::isfinite(d)) {  // a NaN would otherwise compare as no error at all
      e.error = std::numeric_limits<double>::infinity();
      e.at = i;
      return e;
    }
    if (d > worst) worst = d, e.at = i;
  }
  e.error = e.scale > zero_below ? worst / e.scale : worst;
  return e;
}

// Fails the test when the all-zero tensor would be within `tolerance` of `want`: such a case cannot tell a
// kernel that writes nothing from a correct one, so the case, not the op, has to change.
void expect_zeros_fail(const Values& want, double zero_below, double tolerance, const std::string& what) {
  double zeros = tensor_error(std::vector<float>(want.size(), 0.0f), want, zero_below).error;
  EXPECT_GT(zeros, tolerance) << "defective case: an all-zero " << what << " would pass (its error " << zeros
                              << " is within the tolerance " << tolerance
                              << "); change the case's shapes, input scales or weights so the reference is not "
                                 "zero, or leave out what is zero whatever the inputs (no_grad, check_grad)";
}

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
  for (size_t i = 0; i < got.size(); ++i) ASSERT_TRUE(std::isfinite(got[i])) << "non-finite output at " << i;
  expect_zeros_fail(want, kForwardZero, c.forward_tolerance, "output");
  TensorError e = tensor_error(got, want, kForwardZero);
  RecordProperty("forward_error", std::to_string(e.error));
  EXPECT_LE(e.error, c.forward_tolerance) << "at element " << e.at << ": got " << got[e.at] << " want " << want[e.at]
                                          << " (max |want| " << e.scale << ")";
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
  // The rounding of a central difference: that of the objective's terms, divided by the step. A gradient
  // below it is zero as far as finite differences can tell.
  double terms = 0;
  Values y0 = c.reference(ref_inputs);
  for (size_t i = 0; i < y0.size(); ++i) terms += std::abs(y0[i] * double(w[i]));
  double fd_zero = std::numeric_limits<double>::epsilon() * (1.0 + terms) / c.fd_step;
  for (size_t k = 0; k < inputs.size(); ++k) {
    if (std::find(c.no_grad.begin(), c.no_grad.end(), int(k)) != c.no_grad.end()) continue;
    Tensor gk = g.grad(tensors[k]);
    ASSERT_TRUE(gk.valid()) << "input " << k << " got no gradient";
    std::vector<float> got = g.read(gk);
    ASSERT_EQ(got.size(), inputs[k].size()) << "input " << k << " gradient size";
    Values want(got.size());
    for (size_t i = 0; i < got.size(); ++i) {
      std::vector<Values> plus = ref_inputs, minus = ref_inputs;
      plus[k][i] += c.fd_step;
      minus[k][i] -= c.fd_step;
      want[i] = (objective(plus) - objective(minus)) / (2 * c.fd_step);
    }
    expect_zeros_fail(want, fd_zero, c.grad_tolerance, "gradient of input " + std::to_string(k));
    TensorError e = tensor_error(got, want, fd_zero);
    RecordProperty("grad_error_" + std::to_string(k), std::to_string(e.error));
    EXPECT_LE(e.error, c.grad_tolerance) << "input " << k << " element " << e.at << ": got " << got[e.at] << " want "
                                         << want[e.at] << " (max |want| " << e.scale << ")";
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
