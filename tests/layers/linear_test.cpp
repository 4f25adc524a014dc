// Linear with a weight used in row blocks (Graph::parameter_rows), as VGG19's fc6 is on lavapipe, against a float64
// reference: forward, the gradients that land in the one parameter, and an SGD update of every row.
#include <gtest/gtest.h>

#include <cmath>

#include "layers/linear.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/optimizers.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/memory.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

constexpr int64_t kBatch = 5, kIn = 13, kOut = 37;
constexpr double kLr = 0.1;

// loss = sum(c * tanh(x W^T + b)); W is used as blocks of at most 10 rows, as many as keep every block's offset
// a multiple of the storage alignment (16 bytes on lavapipe: 8-row blocks 8, 8, 8, 8, 5).
TEST(Linear, RowBlocksMatchTheFloat64ReferenceAndTrainTheWholeParameter) {
  auto store = std::make_shared<ParameterStore>(11);
  Graph g(test::device(), Graph::Mode::Capture, store);
  Linear fc(g, "fc", kIn, kOut);
  fc.max_block_bytes = 10 * kIn * 4 + 8;
  std::vector<float> x = test::random_floats(size_t(kBatch * kIn), 1), c = test::random_floats(size_t(kBatch * kOut), 2);
  Tensor y = fc(g.constant("x", {kBatch, kIn}, x), Activation::Tanh);
  ASSERT_EQ(y.shape(), (Shape{kBatch, kOut}));
  g.retain(y);
  g.backward(sum(mul(y, g.constant("c", {kBatch, kOut}, c))));
  OptimizerConfig sgd;
  sgd.kind = OptimizerKind::SGD;
  sgd.lr = kLr;
  Optimizer opt(g, sgd);

  // The graph sees the parameters whole; only the blocks are bound.
  std::vector<Tensor> params = g.parameter_tensors();
  ASSERT_EQ(params.size(), 2u);
  EXPECT_EQ(params[0].name(), "fc.weight");
  EXPECT_EQ(params[1].name(), "fc.bias");
  int blocks = 0;
  for (size_t id = 0; id < g.tensor_count(); ++id) blocks += g.info(int(id)).block_of == fc.weight.id();
  const int64_t align_rows = int64_t(storage_alignment(*test::device()) / 4);  // rows, for aligned offsets
  const int64_t rows = 10 / align_rows * align_rows;
  EXPECT_EQ(blocks, (kOut + rows - 1) / rows);
  EXPECT_GE(blocks, 4);

  CompiledStep step = g.compile();
  const int wi = g.info(fc.weight).parameter, bi = g.info(fc.bias).parameter;
  std::vector<float> w0 = store->read_values(wi), b0 = store->read_values(bi);
  step.run();
  std::vector<float> got_y = step.read(y);
  std::vector<float> gw = store->read_grads(wi), gb = store->read_grads(bi);
  std::vector<float> w1 = store->read_values(wi), b1 = store->read_values(bi);

  std::vector<double> want_gw(size_t(kOut * kIn), 0.0), want_gb(size_t(kOut), 0.0);
  for (int64_t n = 0; n < kBatch; ++n)
    for (int64_t o = 0; o < kOut; ++o) {
      double z = b0[size_t(o)];
      for (int64_t i = 0; i < kIn; ++i) z += double(x[size_t(n * kIn + i)]) * w0[size_t(o * kIn + i)];
      double t = std::tanh(z);
      EXPECT_NEAR(got_y[size_t(n * kOut + o)], t, 1e-5) << n << "," << o;
      double dz = c[size_t(n * kOut + o)] * (1 - t * t);
      want_gb[size_t(o)] += dz;
      for (int64_t i = 0; i < kIn; ++i) want_gw[size_t(o * kIn + i)] += dz * x[size_t(n * kIn + i)];
    }
  for (size_t k = 0; k < want_gw.size(); ++k) {
    EXPECT_NEAR(gw[k], want_gw[k], 1e-5) << "weight gradient " << k;
    EXPECT_NEAR(w1[k], w0[k] - kLr * want_gw[k], 1e-5) << "updated weight " << k;
  }
  for (size_t k = 0; k < want_gb.size(); ++k) {
    EXPECT_NEAR(gb[k], want_gb[k], 1e-5) << "bias gradient " << k;
    EXPECT_NEAR(b1[k], b0[k] - kLr * want_gb[k], 1e-5) << "updated bias " << k;
  }
}

TEST(Linear, AnOversizedWeightThatIsNotAParameterIsANamedError) {
  Graph g(test::device());
  Tensor w = g.constant("big_weight", {kOut, kIn}, test::random_floats(size_t(kOut * kIn), 3));
  test::expect_error([&] { linear_in_row_blocks(g.input("x", {2, kIn}), w, Tensor(), Activation::None, 64); },
                     {"'big_weight'", "not a parameter"});
}

TEST(Linear, ParameterRowsChecksTheRange) {
  Graph g(test::device());
  Tensor w = g.parameter("w", {6, 4}, Init::zeros());
  test::expect_error([&] { g.parameter_rows(w, 4, 3); }, {"'w'", "[4, 7)"});
  // Rows of 4 floats: every row starts 16-byte aligned on lavapipe.
  Tensor block = g.parameter_rows(w, 2, 3);
  EXPECT_EQ(block.shape(), (Shape{3, 4}));
  test::expect_error([&] { g.parameter_rows(block, 0, 1); }, {"not a whole parameter"});
  Tensor odd = g.parameter("odd", {6, 3}, Init::zeros());
  test::expect_error([&] { g.parameter_rows(odd, 1, 2); }, {"'odd'", "alignment"});
}

}  // namespace
}  // namespace vkp
