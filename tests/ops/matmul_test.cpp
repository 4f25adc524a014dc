// matmul and linear through the op harness (forward vs float64, backward vs finite differences), for sizes that
// are not multiples of any tile, every transpose combination, batches and shared weights.
#include <gtest/gtest.h>

#include <array>

#include "layers/ops/matmul.h"
#include "op_harness.h"
#include "reference/matmul_ref.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// Stored operand shapes for op(a) = [..., m, k] and op(b) = [..., k, n].
Shape stored(Shape batch, int64_t rows, int64_t cols, bool transposed) {
  batch.push_back(transposed ? cols : rows);
  batch.push_back(transposed ? rows : cols);
  return batch;
}

OpCase matmul_case(Shape batch_a, Shape batch_b, int64_t m, int64_t k, int64_t n, bool ta, bool tb) {
  Shape sa = stored(batch_a, m, k, ta), sb = stored(batch_b, k, n, tb);
  OpCase c;
  c.name = "matmul/" + shape_str(sa) + (ta ? "T" : "") + "x" + shape_str(sb) + (tb ? "T" : "");
  c.input_shapes = {sa, sb};
  c.build = [ta, tb](Graph&, const std::vector<Tensor>& x) { return matmul(x[0], x[1], ta, tb); };
  c.reference = [sa, sb, ta, tb](const std::vector<Values>& x) { return ref::matmul(x[0], sa, x[1], sb, ta, tb); };
  return c;
}

OpCase linear_case(Shape x_shape, int64_t out, bool with_bias, Activation act) {
  Shape sw = {out, x_shape.back()};
  OpCase c;
  c.name = std::string("linear/") + shape_str(x_shape) + "_out" + std::to_string(out) + (with_bias ? "_bias_" : "_") +
           activation_name(act);
  c.input_shapes = {x_shape, sw};
  if (with_bias) c.input_shapes.push_back({out});
  c.build = [with_bias, act](Graph&, const std::vector<Tensor>& x) {
    return linear(x[0], x[1], with_bias ? x[2] : Tensor(), act);
  };
  c.reference = [x_shape, sw, with_bias, act](const std::vector<Values>& x) {
    return ref::linear(x[0], x_shape, x[1], sw, with_bias ? x[2] : Values{}, act);
  };
  return c;
}

// act(x w^T + b + residual): the skip connection in the GEMM epilogue. Inputs x, w, b, residual.
OpCase linear_residual_case(Shape x_shape, int64_t out, Activation act) {
  Shape sw = {out, x_shape.back()}, sy = x_shape;
  sy.back() = out;
  OpCase c;
  c.name = std::string("linear/residual_") + shape_str(x_shape) + "_out" + std::to_string(out) + "_" +
           activation_name(act);
  c.input_shapes = {x_shape, sw, {out}, sy};
  c.build = [act](Graph&, const std::vector<Tensor>& x) { return linear(x[0], x[1], x[2], act, x[3]); };
  c.reference = [x_shape, sw, act](const std::vector<Values>& x) {
    return ref::add_activate(ref::linear(x[0], x_shape, x[1], sw, x[2], Activation::None), x[3], act);
  };
  return c;
}

VKPOSE_OP_CASES(matmul) {
  std::vector<OpCase> cases;
  // Plain products: degenerate, odd and prime sizes, and sizes past one 16 x 64 CPU or 64 x 64 GPU tile.
  for (auto [m, k, n] : std::vector<std::array<int64_t, 3>>{
           {1, 1, 1}, {7, 13, 5}, {17, 3, 29}, {33, 65, 17}, {16, 24, 40}, {70, 9, 67}})
    cases.push_back(matmul_case({}, {}, m, k, n, false, false));
  // Every transpose combination, with dimensions that need padding and with ones that need none.
  for (auto [m, k, n] : std::vector<std::array<int64_t, 3>>{{7, 13, 5}, {16, 24, 8}, {19, 11, 66}})
    for (bool ta : {false, true})
      for (bool tb : {false, true})
        if (ta || tb) cases.push_back(matmul_case({}, {}, m, k, n, ta, tb));
  // Batched, including two batch dimensions, and a rank 2 operand shared by the batch (either side).
  cases.push_back(matmul_case({3}, {3}, 5, 7, 11, false, false));
  cases.push_back(matmul_case({3}, {3}, 5, 7, 11, true, true));
  cases.push_back(matmul_case({2, 3}, {2, 3}, 4, 8, 9, false, true));
  cases.push_back(matmul_case({4}, {}, 5, 7, 3, false, false));
  cases.push_back(matmul_case({4}, {}, 5, 7, 3, false, true));
  cases.push_back(matmul_case({4}, {}, 5, 7, 3, true, false));
  cases.push_back(matmul_case({}, {4}, 5, 7, 3, false, false));
  // Transposed A with K >= 1536 and N >= 1024, which the CPU path copies to its plain layout first (forward
  // only: the finite differences of so long a reduction would take minutes): plain, with a transposed B too, and
  // sizes that need padding after the copy.
  for (bool tb : {false, true}) {
    OpCase c = matmul_case({}, {}, 3, 1537, 1025, true, tb);
    c.check_grad = false;
    cases.push_back(c);
  }

  // linear with every fused activation (and GELU, which runs separately), with and without bias, batch 1 and
  // more than one, and sizes that are not multiples of any tile.
  for (Activation act : {Activation::None, Activation::ReLU, Activation::Sigmoid, Activation::Tanh, Activation::ELU,
                         Activation::GELU}) {
    cases.push_back(linear_case({1, 7}, 3, true, act));
    cases.push_back(linear_case({2, 5, 7}, 3, true, act));
    cases.push_back(linear_case({5, 7}, 3, false, act));
  }
  cases.push_back(linear_case({33, 65}, 17, true, Activation::ReLU));
  cases.push_back(linear_case({33, 65}, 17, false, Activation::None));
  cases.push_back(linear_case({4, 16}, 24, true, Activation::Tanh));
  // The residual in the epilogue: output widths that are and are not multiples of 8 (the CPU kernel's block
  // store and its per-float tail), a batch of sequences, ReLU on the sum, and GELU after it.
  cases.push_back(linear_residual_case({2, 5, 7}, 3, Activation::ReLU));
  cases.push_back(linear_residual_case({33, 65}, 17, Activation::None));
  cases.push_back(linear_residual_case({3, 9, 16}, 24, Activation::None));
  cases.push_back(linear_residual_case({4, 16}, 24, Activation::GELU));
  return cases;
}

TEST(Matmul, ShapeMismatchNamesOpAndShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.constant("a", {3, 5}, std::vector<float>(15, 1.0f));
  Tensor b = g.constant("b", {4, 7}, std::vector<float>(28, 1.0f));
  try {
    matmul(a, b);
    FAIL() << "matmul of [3, 5] and [4, 7] did not throw";
  } catch (const Error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("matmul"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[3, 5]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[4, 7]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("5 and 4"), std::string::npos) << msg;
  }
}

TEST(Matmul, BatchMismatchNamesOpAndShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.constant("a", {2, 3, 5}, std::vector<float>(30, 1.0f));
  Tensor b = g.constant("b", {3, 5, 4}, std::vector<float>(60, 1.0f));
  try {
    matmul(a, b);
    FAIL() << "matmul of [2, 3, 5] and [3, 5, 4] did not throw";
  } catch (const Error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("matmul"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[2, 3, 5]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[3, 5, 4]"), std::string::npos) << msg;
  }
}

TEST(Linear, WeightMismatchNamesOpAndShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {2, 5}, std::vector<float>(10, 1.0f));
  Tensor w = g.constant("w", {3, 4}, std::vector<float>(12, 1.0f));
  try {
    linear(x, w, Tensor());
    FAIL() << "linear of x [2, 5] and weight [3, 4] did not throw";
  } catch (const Error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("linear"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[2, 5]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[3, 4]"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace vkp::test
