// conv2d / conv1d through the op harness (forward vs float64, gradients of input, weight and bias vs central
// differences), plus their shape errors.
#include "layers/ops/conv.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "op_harness.h"
#include "reference/conv_ref.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

struct ConvSpec {
  std::string label;
  Shape x, w;  // [N, C, H, W], [O, C / groups, KH, KW]
  Conv2dOptions opt;
  bool bias = true;
  Activation act = Activation::None;
  bool residual = false;  // act(conv + bias + residual), the residual an input of the output's shape
};

OpCase conv2d_case(const ConvSpec& s) {
  OpCase c;
  c.name = "conv2d/" + s.label;
  c.input_shapes = {s.x, s.w};
  if (s.bias) c.input_shapes.push_back({s.w[0]});
  const size_t r = c.input_shapes.size();
  if (s.residual) {
    c.input_shapes.push_back({s.x[0], s.w[0],
                              ref::conv_out_size(s.x[2], s.w[2], s.opt.stride_h, s.opt.pad_h, s.opt.dilation_h),
                              ref::conv_out_size(s.x[3], s.w[3], s.opt.stride_w, s.opt.pad_w, s.opt.dilation_w)});
  }
  c.build = [s, r](Graph&, const std::vector<Tensor>& in) {
    return conv2d(in[0], in[1], s.bias ? in[2] : Tensor(), s.opt, s.act, s.residual ? in[r] : Tensor());
  };
  c.reference = [s, r](const std::vector<Values>& in) {
    if (s.residual)
      return ref::add_activate(ref::conv2d(in[0], s.x, in[1], s.w, s.bias ? in[2] : Values{}, s.opt), in[r], s.act);
    return ref::conv2d(in[0], s.x, in[1], s.w, s.bias ? in[2] : Values{}, s.opt, s.act);
  };
  return c;
}

// conv1d against the 2-D reference over a height of 1.
OpCase conv1d_case(const std::string& label, Shape x, Shape w, int stride, int padding, int dilation = 1) {
  OpCase c;
  c.name = "conv1d/" + label;
  c.input_shapes = {x, w, {w[0]}};
  c.build = [=](Graph&, const std::vector<Tensor>& in) {
    return conv1d(in[0], in[1], in[2], stride, padding, dilation);
  };
  c.reference = [=](const std::vector<Values>& in) {
    Conv2dOptions o{1, stride, 0, padding, 1, dilation, 1};
    return ref::conv2d(in[0], {x[0], x[1], 1, x[2]}, in[1], {w[0], w[1], 1, w[2]}, in[2], o);
  };
  return c;
}

VKPOSE_OP_CASES(conv) {
  using O = Conv2dOptions;
  std::vector<ConvSpec> specs = {
      {"1x1", {2, 8, 5, 6}, {12, 8, 1, 1}, {}},
      {"3x3_pad1", {2, 3, 7, 7}, {4, 3, 3, 3}, O::square(1, 1)},
      {"7x7_stride2_pad3", {1, 2, 11, 11}, {3, 2, 7, 7}, O::square(2, 3)},
      {"3x3_dilation2", {1, 3, 9, 8}, {4, 3, 3, 3}, O::square(1, 2, 2)},
      {"3x3_groups2", {2, 4, 6, 6}, {6, 2, 3, 3}, O::square(1, 1, 1, 2)},
      {"depthwise", {2, 5, 6, 7}, {5, 1, 3, 3}, O::square(1, 1, 1, 5)},
      {"depthwise_C64", {1, 64, 3, 3}, {64, 1, 3, 3}, O::square(1, 1, 1, 64)},  // one weight-gradient chunk
      {"no_bias", {1, 4, 6, 5}, {3, 4, 3, 3}, O::square(1, 1), false},
      {"relu", {2, 3, 6, 6}, {5, 3, 3, 3}, O::square(1, 1), true, Activation::ReLU},
      {"batch1", {1, 3, 8, 8}, {4, 3, 3, 3}, O::square(1, 1)},
      {"batch3", {3, 2, 5, 5}, {3, 2, 3, 3}, O::square(1, 1)},
      {"odd_C3_O5_11x13", {1, 3, 11, 13}, {5, 3, 3, 3}, O::square(1, 1)},
      // Asymmetric options, a kernel smaller than its stride, and sizes past one tile of every kernel variant:
      // output channels (CPU 32 / 64, GPU 64), input channels, (c, kw) pairs and output columns (64 lanes).
      {"3x1_stride2x1_pad1x0", {1, 3, 9, 5}, {4, 3, 3, 1}, {2, 1, 1, 0, 1, 1, 1}},
      {"1x1_stride2", {2, 4, 7, 7}, {5, 4, 1, 1}, O::square(2)},
      {"2x2_stride2_groups3", {1, 6, 8, 6}, {9, 2, 2, 2}, {2, 2, 0, 0, 1, 1, 3}},
      {"1x1_O40", {1, 6, 4, 5}, {40, 6, 1, 1}, {}},
      {"3x3_O36", {1, 4, 4, 4}, {36, 4, 3, 3}, O::square(1, 1)},
      {"1x1_O70", {1, 2, 3, 3}, {70, 2, 1, 1}, {}},  // also the transposed 1x1 weight gradient (O > C)
      {"1x1_groups2_O12", {1, 4, 3, 4}, {12, 2, 1, 1}, O::square(1, 0, 1, 2)},
      {"3x3_C90_O2", {1, 90, 4, 4}, {2, 90, 3, 3}, O::square(1, 1)},
      {"3x3_stride2_C18", {1, 18, 5, 5}, {2, 18, 3, 3}, O::square(2, 1)},
      // Backward-data phases: stride 3 with dilation 2 (taps every 3rd), stride = dilation (all or no taps per
      // phase), and an input shorter than the stride (empty phases).
      {"3x3_stride3_dilation2", {1, 3, 10, 9}, {4, 3, 3, 3}, {3, 3, 1, 1, 2, 2, 1}},
      {"3x3_stride2_dilation2", {1, 2, 9, 9}, {3, 2, 3, 3}, {2, 2, 2, 2, 2, 2, 1}},
      {"1x1_stride3_short", {2, 3, 2, 5}, {2, 3, 1, 1}, O::square(3)},
      {"wide_20x20", {2, 2, 20, 20}, {3, 2, 3, 3}, O::square(1, 1)},
      {"sigmoid", {1, 2, 5, 5}, {3, 2, 3, 3}, O::square(1, 1), true, Activation::Sigmoid},
      {"gelu", {1, 2, 5, 5}, {3, 2, 3, 3}, O::square(1, 1), true, Activation::GELU},
      // The 1x1 path through the GEMM kernels (bias per row, strided subsample, batched weight gradient):
      // positions and channels that are no multiple of 8, past one 24 x 128 CPU tile and one 64 x 64 GPU tile.
      {"1x1_relu_batch3_C13_O9_7x5", {3, 13, 7, 5}, {9, 13, 1, 1}, {}, true, Activation::ReLU},
      {"1x1_gelu_batch1", {1, 5, 3, 3}, {7, 5, 1, 1}, {}, true, Activation::GELU},
      {"1x1_stride2x3_9x7", {2, 6, 9, 7}, {10, 6, 1, 1}, {2, 3, 0, 0, 1, 1, 1}},
      {"1x1_C70_O3", {2, 70, 3, 3}, {3, 70, 1, 1}, {}},
      {"1x1_no_bias_O30_10x20", {1, 4, 10, 20}, {30, 4, 1, 1}, {}, false},
      {"1x1_dilation2", {1, 3, 5, 5}, {4, 3, 1, 1}, {1, 1, 0, 0, 2, 2, 1}},
      // Batched 1x1 convolutions over one position per image and strided to 2x2.
      {"1x1_batch5_1x1_spatial", {5, 16, 1, 1}, {24, 16, 1, 1}, {}},
      {"1x1_batch3_2x2_stride2", {3, 6, 3, 3}, {10, 6, 1, 1}, O::square(2)},
      // A residual block's last conv with the skip sum: in the GEMM epilogue (1x1, plain and strided), and
      // after the direct kernel (3x3).
      {"1x1_residual_relu_batch2_C6_O9_5x7", {2, 6, 5, 7}, {9, 6, 1, 1}, {}, true, Activation::ReLU, true},
      {"1x1_residual_stride2_no_bias", {2, 4, 7, 7}, {8, 4, 1, 1}, O::square(2), false, Activation::None, true},
      {"3x3_residual_relu", {2, 3, 6, 5}, {4, 3, 3, 3}, O::square(1, 1), true, Activation::ReLU, true},
  };
  std::vector<OpCase> cases;
  for (const ConvSpec& s : specs) cases.push_back(conv2d_case(s));
  cases.push_back(conv1d_case("k3_pad1", {2, 4, 12}, {6, 4, 3}, 1, 1));
  cases.push_back(conv1d_case("k3_stride2", {2, 3, 13}, {5, 3, 3}, 2, 1));
  cases.push_back(conv1d_case("k5_dilation2", {1, 3, 16}, {4, 3, 5}, 1, 4, 2));
  return cases;
}

// Three stacked convolutions (stride 1 and 2, so both backward-data paths run) in a compiled step, replayed, against
// the same graph run eagerly: the planner's reuse and the recorder's barriers must not change any value.
TEST(conv, CompiledStepMatchesEager) {
  const std::vector<Shape> shapes = {{8, 3, 3, 3}, {8}, {6, 8, 3, 3}, {5, 6, 1, 1}};
  auto build = [&](Graph& g, Tensor x) {
    std::vector<Tensor> p;
    for (size_t k = 0; k < shapes.size(); ++k)
      p.push_back(g.parameter("p" + std::to_string(k), shapes[k],
                              Init::from(random_floats(size_t(numel(shapes[k])), 40 + k, -0.5, 0.5))));
    Tensor y = conv2d(x, p[0], p[1], Conv2dOptions::square(1, 1), Activation::ReLU);
    y = conv2d(y, p[2], Tensor(), Conv2dOptions::square(1, 1));
    y = conv2d(y, p[3], Tensor(), Conv2dOptions::square(2));
    g.backward(sum(mul(y, y)));
    return p;
  };
  Shape xs = {2, 3, 9, 9};
  std::vector<float> xv = random_floats(size_t(numel(xs)), 50);

  Graph eager(device(), Graph::Mode::Eager);
  std::vector<Tensor> pe = build(eager, eager.constant("x", xs, xv));
  Graph captured(device(), Graph::Mode::Capture);
  Tensor x = captured.input("x", xs);
  std::vector<Tensor> pc = build(captured, x);
  for (Tensor p : pc) captured.retain(captured.grad(p));
  CompiledStep step = captured.compile();
  step.upload(x, xv);
  for (int run = 0; run < 2; ++run) {
    step.run();
    for (size_t k = 0; k < pc.size(); ++k) {
      std::vector<float> want = eager.read(eager.grad(pe[k])), got = step.read(captured.grad(pc[k]));
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i)
        EXPECT_NEAR(got[i], want[i], 1e-4 * (1 + std::abs(want[i]))) << "run " << run << " param " << k << " at " << i;
    }
  }
}

// The message of the Error `fn` throws (a test failure when it throws none).
std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

struct ConvErrors : testing::Test {
  Graph g{device(), Graph::Mode::Eager};
  Tensor zeros(const std::string& name, const Shape& s) {
    return g.constant(name, s, std::vector<float>(size_t(numel(s)), 0.0f));
  }
};

TEST_F(ConvErrors, ChannelMismatchNamesBothTensorsAndShapes) {
  Tensor x = zeros("x", {1, 4, 8, 8}), w = zeros("w", {8, 3, 3, 3});
  std::string msg = error_of([&] { conv2d(x, w, Tensor()); });
  EXPECT_NE(msg.find("conv2d: input 'x' [1, 4, 8, 8] has 4 channels, weight 'w' [8, 3, 3, 3] expects 3 (groups 1)"),
            std::string::npos)
      << msg;
}

TEST_F(ConvErrors, GroupsMustDivideChannels) {
  Tensor x = zeros("x", {1, 4, 8, 8}), w = zeros("w", {6, 2, 3, 3});
  std::string msg = error_of([&] { conv2d(x, w, Tensor(), Conv2dOptions::square(1, 0, 1, 4)); });
  EXPECT_NE(msg.find("conv2d: weight 'w' [6, 2, 3, 3] has 6 output channels, which groups 4 does not divide"),
            std::string::npos)
      << msg;
  msg = error_of([&] { conv2d(x, w, Tensor(), Conv2dOptions::square(1, 0, 1, 3)); });
  EXPECT_NE(msg.find("input 'x' [1, 4, 8, 8] has 4 channels, weight 'w' [6, 2, 3, 3] expects 6 (groups 3)"),
            std::string::npos)
      << msg;
}

TEST_F(ConvErrors, BiasAndRanksAreChecked) {
  Tensor x = zeros("x", {1, 3, 8, 8}), w = zeros("w", {8, 3, 3, 3}), b = zeros("b", {5});
  std::string msg = error_of([&] { conv2d(x, w, b); });
  EXPECT_NE(msg.find("conv2d: bias 'b' [5] must be [8] for weight 'w' [8, 3, 3, 3]"), std::string::npos) << msg;
  msg = error_of([&] { conv2d(zeros("flat", {3, 8, 8}), w, Tensor()); });
  EXPECT_NE(msg.find("conv2d: input 'flat' must be [N, C, H, W], has shape [3, 8, 8]"), std::string::npos) << msg;
  msg = error_of([&] { conv2d(x, zeros("w2", {8, 27}), Tensor()); });
  EXPECT_NE(msg.find("conv2d: weight 'w2' must be [O, C/groups, KH, KW], has shape [8, 27]"), std::string::npos) << msg;
}

TEST_F(ConvErrors, OptionsAndTooSmallInputs) {
  Tensor x = zeros("x", {1, 3, 4, 4}), w = zeros("w", {2, 3, 5, 5});
  std::string msg = error_of([&] { conv2d(x, w, Tensor()); });
  EXPECT_NE(msg.find("conv2d: input 'x' [1, 3, 4, 4] is too small for kernel 5x5 (dilation 1x1, padding 0x0)"),
            std::string::npos)
      << msg;
  EXPECT_NE(error_of([&] {
              conv2d(x, w, Tensor(), Conv2dOptions::square(0, 2));
            }).find("conv2d: stride must be at least 1, is 0x0"),
            std::string::npos);
  EXPECT_NE(error_of([&] {
              conv2d(x, w, Tensor(), {1, 1, -1, 0, 1, 1, 1});
            }).find("conv2d: padding must not be negative, is -1x0"),
            std::string::npos);
}

TEST_F(ConvErrors, Conv1dNamesItsOwnShapes) {
  Tensor x = zeros("x", {2, 4, 10}), w = zeros("w", {6, 3, 3});
  std::string msg = error_of([&] { conv1d(x, w, Tensor()); });
  EXPECT_NE(msg.find("conv1d: input 'x' [2, 4, 10] has 4 channels, weight 'w' [6, 3, 3] expects 3 (groups 1)"),
            std::string::npos)
      << msg;
  msg = error_of([&] { conv1d(x, zeros("w4", {6, 4, 1, 3}), Tensor()); });
  EXPECT_NE(msg.find("conv1d: weight 'w4' must be [O, C/groups, K], has shape [6, 4, 1, 3]"), std::string::npos) << msg;
  msg = error_of([&] { conv1d(zeros("short", {1, 4, 2}), zeros("w5", {2, 4, 5}), Tensor()); });
  EXPECT_NE(msg.find("conv1d: input 'short' [1, 4, 2] is too small for kernel 5 (dilation 1, padding 0)"),
            std::string::npos)
      << msg;
}

}  // namespace
}  // namespace vkp::test
