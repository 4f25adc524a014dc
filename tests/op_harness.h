#pragma once
// The op harness: every op family registers cases here (an op builder and its float64 CPU reference);
// one parameterized test runs each case's forward against the reference and its backward against central
// finite differences of the reference. Adding an op means adding a case, nothing else.
#include <functional>
#include <string>
#include <vector>

#include "runtime/graph.h"

namespace vkp::test {

using Values = std::vector<double>;

struct OpCase {
  std::string name;                 // "<op>/<shape label>", unique; the test name
  std::vector<Shape> input_shapes;  // f32 inputs, all differentiable unless listed in no_grad
  std::function<Tensor(Graph&, const std::vector<Tensor>&)> build;
  // The float64 reference: output values (row-major, the op's output shape) from the inputs.
  std::function<Values(const std::vector<Values>&)> reference;
  std::vector<int> no_grad;         // inputs without a gradient check (indices, masks)
  double lo = -1.0, hi = 1.0;       // input value range
  // Inputs drawn from a custom generator instead (e.g. away from a kink); given (input index, values).
  std::function<void(int, std::vector<float>&)> adjust_input;
  // Per tensor: max_i |device_i - reference_i| / max_i |reference_i|, absolute where the reference is zero up
  // to its rounding (see op_harness.cpp). A case in which an all-zero result would be within its tolerance fails
  // as defective; leave out a gradient that is zero whatever the inputs (no_grad, check_grad). The worst errors
  // are recorded as test properties (--gtest_output=xml:...).
  double forward_tolerance = 1e-4;
  double grad_tolerance = 2e-3;     // same measure for each input's gradient
  double fd_step = 1e-6;
  bool check_grad = true;         // false: forward-only (no gradient test is instantiated for the case)
};

// Called from static initializers of the family test files.
bool register_op_cases(const std::vector<OpCase>& cases);
const std::vector<OpCase>& op_cases();

}  // namespace vkp::test

// In a family's test file:  VKPOSE_OP_CASES(eltwise) { return { OpCase{...}, ... }; }
#define VKPOSE_OP_CASES(family)                                                         \
  static std::vector<::vkp::test::OpCase> family##_op_cases();                          \
  [[maybe_unused]] static const bool family##_registered =                              \
      ::vkp::test::register_op_cases(family##_op_cases());                              \
  static std::vector<::vkp::test::OpCase> family##_op_cases()
