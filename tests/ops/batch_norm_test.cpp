// BatchNorm2d through the op harness (Train, Eval, Frozen), the running statistics of a replayed step against
// PyTorch's update rule, the module's gradients, conv+BN folding, and argument errors.
#include "layers/ops/batch_norm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/optimizers.h"
#include "op_harness.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

constexpr double kEps = 1e-5;

struct ChannelStats {
  Values mean, biased_var, unbiased_var;
};

ChannelStats channel_stats(const Values& x, const Shape& s) {
  const int64_t n = s[0], c = s[1], hw = s[2] * s[3], m = n * hw;
  ChannelStats st{Values(size_t(c), 0.0), Values(size_t(c), 0.0), Values(size_t(c), 0.0)};
  for (int64_t ch = 0; ch < c; ++ch) {
    double sum = 0, sq = 0;
    for (int64_t b = 0; b < n; ++b)
      for (int64_t i = 0; i < hw; ++i) sum += x[size_t((b * c + ch) * hw + i)];
    double mean = sum / double(m);
    for (int64_t b = 0; b < n; ++b)
      for (int64_t i = 0; i < hw; ++i) sq += std::pow(x[size_t((b * c + ch) * hw + i)] - mean, 2);
    st.mean[size_t(ch)] = mean;
    st.biased_var[size_t(ch)] = sq / double(m);
    st.unbiased_var[size_t(ch)] = m > 1 ? sq / double(m - 1) : 0.0;
  }
  return st;
}

// y = (x - mean) / sqrt(var + eps) * gamma + beta per channel; null gamma / beta: no affine.
Values batch_norm_ref(const Values& x, const Shape& s, const Values& mean, const Values& var, const Values* gamma,
                      const Values* beta) {
  const int64_t c = s[1], hw = s[2] * s[3];
  Values y(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    size_t ch = size_t((int64_t(i) / hw) % c);
    double v = (x[i] - mean[ch]) / std::sqrt(var[ch] + kEps);
    if (gamma) v *= (*gamma)[ch];
    if (beta) v += (*beta)[ch];
    y[i] = v;
  }
  return y;
}

// Inputs: x, gamma, beta (with affine). The running statistics are made inside the graph: Train updates them
// but the output does not depend on them.
OpCase train_case(Shape s, bool affine) {
  OpCase c;
  c.name = "batch_norm2d/train_" + shape_str(s) + (affine ? "" : "_no_affine");
  c.input_shapes = {s};
  if (affine) c.input_shapes.insert(c.input_shapes.end(), {{s[1]}, {s[1]}});
  c.build = [s, affine](Graph& g, const std::vector<Tensor>& x) {
    Tensor rm = g.constant("running_mean", {s[1]}, std::vector<float>(size_t(s[1]), 0.0f));
    Tensor rv = g.constant("running_var", {s[1]}, std::vector<float>(size_t(s[1]), 1.0f));
    return batch_norm2d(x[0], affine ? x[1] : Tensor(), affine ? x[2] : Tensor(), rm, rv, BatchNormMode::Train, 0.1f,
                        float(kEps));
  };
  c.reference = [s, affine](const std::vector<Values>& x) {
    ChannelStats st = channel_stats(x[0], s);
    return batch_norm_ref(x[0], s, st.mean, st.biased_var, affine ? &x[1] : nullptr, affine ? &x[2] : nullptr);
  };
  return c;
}

// Inputs: x, gamma, beta, running_mean, running_var (the last two without a gradient check: none flows to them).
OpCase running_stats_case(Shape s, BatchNormMode mode) {
  OpCase c;
  c.name = std::string("batch_norm2d/") + batch_norm_mode_name(mode) + "_" + shape_str(s);
  c.input_shapes = {s, {s[1]}, {s[1]}, {s[1]}, {s[1]}};
  c.no_grad = mode == BatchNormMode::Frozen ? std::vector<int>{1, 2, 3, 4} : std::vector<int>{3, 4};
  c.adjust_input = [](int index, std::vector<float>& v) {
    if (index == 4)
      for (float& var : v) var = 1.0f + 0.7f * var;  // a variance in [0.3, 1.7]
  };
  c.build = [mode](Graph&, const std::vector<Tensor>& x) {
    return batch_norm2d(x[0], x[1], x[2], x[3], x[4], mode, 0.1f, float(kEps));
  };
  c.reference = [s](const std::vector<Values>& x) { return batch_norm_ref(x[0], s, x[3], x[4], &x[1], &x[2]); };
  return c;
}

// relu(BN(x) + residual) and relu(BN(x)) as one op, in each mode. Inputs: x, gamma, beta, [residual]; Eval and
// Frozen read the running statistics from constants (a variance in [0.3, 1.7]).
OpCase fused_case(Shape s, BatchNormMode mode, bool residual, Activation act) {
  OpCase c;
  c.name = std::string("batch_norm2d/fused_") + batch_norm_mode_name(mode) + "_" + shape_str(s) +
           (residual ? "_residual_" : "_") + activation_name(act);
  c.input_shapes = {s, {s[1]}, {s[1]}};
  if (residual) c.input_shapes.push_back(s);
  if (mode == BatchNormMode::Frozen) c.no_grad = {1, 2};
  std::vector<float> rm(static_cast<size_t>(s[1])), rv(static_cast<size_t>(s[1]));
  for (size_t i = 0; i < rm.size(); ++i) {
    rm[i] = 0.1f * float(i) - 0.2f;
    rv[i] = 0.3f + 1.4f * float(i) / float(rm.size());
  }
  c.build = [=](Graph& g, const std::vector<Tensor>& x) {
    Tensor mean = g.constant("running_mean", {s[1]}, rm);
    Tensor var = g.constant("running_var", {s[1]}, rv);
    return batch_norm2d(x[0], x[1], x[2], mean, var, mode, 0.1f, float(kEps), act, residual ? x[3] : Tensor());
  };
  c.reference = [=](const std::vector<Values>& x) {
    Values mean = to_double(rm), var = to_double(rv);
    if (mode == BatchNormMode::Train) {
      ChannelStats st = channel_stats(x[0], s);
      mean = st.mean, var = st.biased_var;
    }
    Values y = batch_norm_ref(x[0], s, mean, var, &x[1], &x[2]);
    for (size_t i = 0; i < y.size(); ++i) {
      if (residual) y[i] += x[3][i];
      if (act == Activation::ReLU) y[i] = std::max(y[i], 0.0);
    }
    return y;
  };
  return c;
}

VKPOSE_OP_CASES(batch_norm) {
  std::vector<OpCase> cases;
  for (Shape s : std::vector<Shape>{{2, 3, 5, 7}, {1, 4, 3, 3}, {3, 1, 1, 1}}) cases.push_back(train_case(s, true));
  cases.push_back(train_case({2, 3, 5, 7}, false));
  // More values per channel than a GPU-profile workgroup holds (256): the strided loop and the partial sums.
  cases.push_back(train_case({3, 2, 11, 10}, true));
  for (Shape s : std::vector<Shape>{{2, 3, 5, 7}, {1, 4, 3, 3}})
    cases.push_back(running_stats_case(s, BatchNormMode::Eval));
  cases.push_back(running_stats_case({2, 3, 5, 7}, BatchNormMode::Frozen));
  // The fused ends of residual blocks: the ReLU alone (its mask inside BN's backward kernels), with the skip
  // sum, and the sum alone; in Train over more values per channel than one GPU workgroup holds.
  for (bool residual : {false, true}) cases.push_back(fused_case({2, 3, 5, 7}, BatchNormMode::Train, residual,
                                                                 Activation::ReLU));
  cases.push_back(fused_case({3, 2, 11, 10}, BatchNormMode::Train, false, Activation::ReLU));
  cases.push_back(fused_case({2, 3, 5, 7}, BatchNormMode::Train, true, Activation::None));
  cases.push_back(fused_case({1, 4, 3, 3}, BatchNormMode::Eval, false, Activation::ReLU));
  cases.push_back(fused_case({1, 4, 3, 3}, BatchNormMode::Eval, true, Activation::ReLU));
  cases.push_back(fused_case({2, 3, 5, 7}, BatchNormMode::Frozen, true, Activation::ReLU));
  // Element counts that are multiples of 8 take the CPU kernels' 8-per-invocation path (BLOCK8); 3 x 3 images put
  // a block across channels.
  cases.push_back(train_case({2, 4, 3, 3}, true));
  cases.push_back(fused_case({2, 4, 3, 3}, BatchNormMode::Train, true, Activation::ReLU));
  cases.push_back(fused_case({2, 4, 3, 3}, BatchNormMode::Eval, true, Activation::ReLU));
  return cases;
}

// Three replays of a compiled training step (forward, backward, AdamW with weight decay) update the running
// statistics by PyTorch's rule, and only gamma and beta are trained: the decay must not touch the buffers.
// An evaluation graph over the same parameters then normalizes with them and the trained gamma and beta.
TEST(BatchNorm, RunningStatisticsFollowPyTorchAcrossReplays) {
  const Shape s = {2, 3, 4, 5};
  const float momentum = 0.25f;
  auto store = std::make_shared<ParameterStore>(3);
  Graph g(device(), Graph::Mode::Capture, store);
  BatchNorm2d bn(g, "backbone.bn1", s[1], momentum);
  Tensor x = g.input("x", s);
  Tensor y = bn(x);  // Train: the graph is training
  Tensor loss = sum(mul(y, g.constant("w", s, random_floats(size_t(numel(s)), 9))));
  g.backward(loss);
  AdamW opt(g, {.lr = 1e-2, .weight_decay = 0.5});
  g.retain(y);
  CompiledStep step = g.compile();

  Values running_mean(3, 0.0), running_var(3, 1.0);
  std::vector<float> last_x;
  for (int run = 0; run < 3; ++run) {
    last_x = random_floats(size_t(numel(s)), 100 + uint64_t(run), -2.0 + run, 3.0);
    step.upload(x, last_x);
    step.run();
    ChannelStats st = channel_stats(to_double(last_x), s);
    for (size_t ch = 0; ch < 3; ++ch) {
      running_mean[ch] = (1 - momentum) * running_mean[ch] + momentum * st.mean[ch];
      running_var[ch] = (1 - momentum) * running_var[ch] + momentum * st.unbiased_var[ch];
    }
  }
  std::vector<float> got_mean = step.read(bn.running_mean), got_var = step.read(bn.running_var);
  for (size_t ch = 0; ch < 3; ++ch) {
    EXPECT_NEAR(got_mean[ch], running_mean[ch], 1e-5 * (1 + std::abs(running_mean[ch]))) << ch;
    EXPECT_NEAR(got_var[ch], running_var[ch], 1e-5 * (1 + running_var[ch])) << ch;
  }
  // Gamma and beta moved (the buffers are checked above against the update rule alone).
  std::vector<float> gamma = step.read(bn.weight), beta = step.read(bn.bias);
  EXPECT_NE(gamma, std::vector<float>(3, 1.0f));
  EXPECT_NE(beta, std::vector<float>(3, 0.0f));
  EXPECT_FALSE(g.grad(bn.running_mean).valid());
  EXPECT_FALSE(g.grad(bn.running_var).valid());

  Graph eval(device(), Graph::Mode::Capture, store);
  eval.training = false;
  BatchNorm2d eval_bn(eval, "backbone.bn1", s[1], momentum);
  Tensor ex = eval.input("x", s);
  Tensor ey = eval_bn(ex);
  eval.retain(ey);
  CompiledStep eval_step = eval.compile();
  eval_step.upload(ex, last_x);
  eval_step.run();
  Values gamma_d = to_double(gamma), beta_d = to_double(beta);
  Values want = batch_norm_ref(to_double(last_x), s, running_mean, running_var, &gamma_d, &beta_d);
  std::vector<float> got = eval_step.read(ey);
  for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-4 * (1 + std::abs(want[i]))) << i;
  // Evaluation leaves the running statistics alone.
  EXPECT_EQ(eval_step.read(eval_bn.running_mean), got_mean);
  EXPECT_EQ(eval_step.read(eval_bn.running_var), got_var);
}

TEST(BatchNorm, FrozenGivesNoGammaOrBetaGradient) {
  Graph g(device(), Graph::Mode::Eager);
  BatchNorm2d bn(g, "bn", 2);
  bn.frozen = true;
  Tensor x = g.constant("x", {1, 2, 2, 2}, random_floats(8, 4), true);
  Tensor y = bn(x);
  g.backward_from(y, g.constant("dy", y.shape(), std::vector<float>(8, 1.0f)));
  EXPECT_FALSE(g.grad(bn.weight).valid());
  EXPECT_FALSE(g.grad(bn.bias).valid());
  ASSERT_TRUE(g.grad(x).valid());
  // gamma = 1, running_var = 1: dx = dy / sqrt(1 + eps).
  for (float v : g.read(g.grad(x))) EXPECT_NEAR(v, 1.0 / std::sqrt(1.0 + kEps), 1e-6);
}

TEST(BatchNorm, ModuleFollowsGraphTrainingAndTrainsOnlyGammaAndBeta) {
  Graph g(device(), Graph::Mode::Eager);
  BatchNorm2d bn(g, "bn", 3);
  EXPECT_FALSE(bn.running_mean.requires_grad());
  EXPECT_FALSE(bn.running_var.requires_grad());
  std::vector<float> xv = random_floats(2 * 3 * 2 * 2, 5, 1.0, 4.0);
  Tensor y = bn(g.constant("x", {2, 3, 2, 2}, xv));
  g.backward_from(y, g.constant("dy", y.shape(), random_floats(24, 6)));
  EXPECT_TRUE(g.grad(bn.weight).valid());
  EXPECT_TRUE(g.grad(bn.bias).valid());
  EXPECT_FALSE(g.grad(bn.running_mean).valid());
  // One Train step from (0, 1) with momentum 0.1.
  ChannelStats st = channel_stats(to_double(xv), {2, 3, 2, 2});
  std::vector<float> rm = g.read(bn.running_mean), rv = g.read(bn.running_var);
  for (size_t ch = 0; ch < 3; ++ch) {
    EXPECT_NEAR(rm[ch], 0.1 * st.mean[ch], 1e-6);
    EXPECT_NEAR(rv[ch], 0.9 + 0.1 * st.unbiased_var[ch], 1e-6);
  }

  g.training = false;  // Eval: normalizes with the running statistics and leaves them alone
  Tensor x2 = g.constant("x2", {2, 3, 2, 2}, xv);
  std::vector<float> ey = g.read(bn(x2));
  Values want = batch_norm_ref(to_double(xv), {2, 3, 2, 2}, to_double(rm), to_double(rv), nullptr, nullptr);
  for (size_t i = 0; i < ey.size(); ++i) EXPECT_NEAR(ey[i], want[i], 1e-5 * (1 + std::abs(want[i]))) << i;
  EXPECT_EQ(g.read(bn.running_mean), rm);
}

// A 1x1 convolution (per-pixel matrix product, written out) followed by BN in inference equals the folded
// convolution; the device's Eval batch norm agrees with both.
TEST(BatchNorm, FoldIntoConvolutionMatchesConvThenBatchNorm) {
  const int64_t n = 2, ci = 3, co = 4, hw = 6;
  std::vector<float> x = random_floats(size_t(n * ci * hw), 11), w = random_floats(size_t(co * ci), 12);
  std::vector<float> bias = random_floats(size_t(co), 13), gamma = random_floats(size_t(co), 14, 0.5, 2.0);
  std::vector<float> beta = random_floats(size_t(co), 15), mean = random_floats(size_t(co), 16);
  std::vector<float> var = random_floats(size_t(co), 17, 0.1, 3.0);
  auto conv1x1 = [&](const std::vector<float>& weight, const std::vector<float>& b) {
    Values z(size_t(n * co * hw));
    for (int64_t i = 0; i < n; ++i)
      for (int64_t o = 0; o < co; ++o)
        for (int64_t p = 0; p < hw; ++p) {
          double acc = b.empty() ? 0.0 : b[size_t(o)];
          for (int64_t k = 0; k < ci; ++k) acc += double(weight[size_t(o * ci + k)]) * x[size_t((i * ci + k) * hw + p)];
          z[size_t((i * co + o) * hw + p)] = acc;
        }
    return z;
  };
  const Shape zs = {n, co, 2, 3};
  Values gamma_d = to_double(gamma), beta_d = to_double(beta);
  for (bool with_bias : {true, false}) {
    std::vector<float> b = with_bias ? bias : std::vector<float>{};
    Values z = conv1x1(w, b);
    Values want = batch_norm_ref(z, zs, to_double(mean), to_double(var), &gamma_d, &beta_d);
    FoldedConv folded = fold_conv_bn(w, b, gamma, beta, mean, var, float(kEps));
    ASSERT_EQ(folded.weight.size(), w.size());
    ASSERT_EQ(folded.bias.size(), size_t(co));
    Values got = conv1x1(folded.weight, folded.bias);
    for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-5 * (1 + std::abs(want[i]))) << i;

    Graph g(device(), Graph::Mode::Eager);
    std::vector<float> zf(z.begin(), z.end());
    Tensor y = batch_norm2d(g.constant("z", zs, zf), g.constant("gamma", {co}, gamma), g.constant("beta", {co}, beta),
                            g.constant("mean", {co}, mean), g.constant("var", {co}, var), BatchNormMode::Eval);
    std::vector<float> device_y = g.read(y);
    for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(device_y[i], got[i], 1e-4 * (1 + std::abs(got[i]))) << i;
  }
}

TEST(BatchNorm, ErrorsNameTheOpTheTensorsAndTheShapes) {
  Graph g(device(), Graph::Mode::Eager);
  BatchNorm2d bn1(g, "bn1", 32);
  Tensor x = g.constant("x", {2, 64, 2, 2}, std::vector<float>(512, 0.0f));
  expect_error([&] { bn1(x); }, {"batch_norm2d: gamma 'bn1.weight' has shape [32], input 'x' has 64 channels"});
  Tensor single = g.constant("single", {1, 32, 1, 1}, std::vector<float>(32, 0.0f));
  expect_error([&] { bn1(single, BatchNormMode::Train); },
               {"batch_norm2d", "more than one value per channel", "'single'"});
  EXPECT_NO_THROW(bn1(single, BatchNormMode::Eval));
  Tensor flat = g.constant("flat", {4, 32}, std::vector<float>(128, 0.0f));
  expect_error([&] { bn1(flat); }, {"batch_norm2d", "'flat'", "[N, C, H, W]", "[4, 32]"});
  Tensor x32 = g.constant("x32", {2, 32, 1, 2}, std::vector<float>(128, 0.0f));
  expect_error([&] { batch_norm2d(x32, bn1.weight, bn1.bias, Tensor(), bn1.running_var, BatchNormMode::Eval); },
               {"batch_norm2d", "running_mean and running_var are required", "'x32'"});
  expect_error(
      [&] { batch_norm2d(x32, bn1.weight, bn1.bias, bn1.running_mean, bn1.running_var, BatchNormMode::Train, 1.5f); },
      {"batch_norm2d", "momentum", "1.5"});

  expect_error(
      [&] {
        fold_conv_bn(std::vector<float>(10), {}, {1, 1, 1}, {0, 0, 0}, {0, 0, 0}, {1, 1, 1});
      },
      {"fold_conv_bn", "10 values", "3 output channels"});
  expect_error(
      [&] {
        fold_conv_bn(std::vector<float>(6), {}, {1, 1, 1}, {0, 0}, {0, 0, 0}, {1, 1, 1});
      },
      {"fold_conv_bn", "beta has 2 values"});
  expect_error(
      [&] {
        fold_conv_bn(std::vector<float>(6), {1}, {1, 1, 1}, {0, 0, 0}, {0, 0, 0}, {1, 1, 1});
      },
      {"fold_conv_bn", "bias has 1 values"});
}

}  // namespace
}  // namespace vkp::test
