// The self-attention distillation block (Conv1d k3 + ReLU + AvgPool over tokens) through the op harness against a
// float64 reference written here from eq. 11, over odd lengths in both rounding modes, a length of 1, the paper's
// stride 3 and a padded window; plus the module's parameters.
#include "layers/distillation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "op_harness.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// x [B, T, C], w [O, C, 3], bias [O] -> [B, T', O]: y_t = ReLU(b + sum_{k, c} w[o, c, k] x[t + k - 1, c]) (zero
// padded), then the mean over each window [t' s - p, t' s - p + kernel) clipped to [-p, T + p) for the divisor and to
// [0, T) for the sum (PyTorch's avg_pool with count_include_pad).
Values distill_reference(const Values& x, const Values& w, const Values& bias, int64_t batch, int64_t t, int64_t c,
                         int64_t o, const DistillationOptions& opt) {
  Values conv(size_t(batch * t * o));
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t i = 0; i < t; ++i)
      for (int64_t oc = 0; oc < o; ++oc) {
        double acc = bias.empty() ? 0.0 : bias[size_t(oc)];
        for (int64_t k = 0; k < 3; ++k) {
          int64_t src = i + k - 1;
          if (src < 0 || src >= t) continue;
          for (int64_t ic = 0; ic < c; ++ic)
            acc += w[size_t((oc * c + ic) * 3 + k)] * x[size_t((b * t + src) * c + ic)];
        }
        conv[size_t((b * t + i) * o + oc)] = std::max(acc, 0.0);
      }
  int64_t k = opt.pool_kernel, s = opt.pool_stride, p = opt.pool_padding;
  int64_t span = t + 2 * p - k;
  int64_t out = (opt.ceil_mode ? (span + s - 1) / s : span / s) + 1;
  if (opt.ceil_mode && (out - 1) * s >= t + p) --out;
  Values y(size_t(batch * out * o));
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t j = 0; j < out; ++j) {
      int64_t start = j * s - p, end = std::min(start + k, t + p);
      int64_t divisor = end - start;
      for (int64_t oc = 0; oc < o; ++oc) {
        double acc = 0;
        for (int64_t i = std::max<int64_t>(start, 0); i < std::min(end, t); ++i)
          acc += conv[size_t((b * t + i) * o + oc)];
        y[size_t((b * out + j) * o + oc)] = acc / double(divisor);
      }
    }
  return y;
}

OpCase distill_case(const std::string& label, int64_t batch, int64_t t, int64_t c, int64_t o, DistillationOptions opt,
                    bool bias = true) {
  OpCase oc;
  oc.name = "self_attention_distillation/" + label;
  oc.input_shapes = {{batch, t, c}, {o, c, 3}};
  if (bias) oc.input_shapes.push_back({o});
  oc.build = [=](Graph&, const std::vector<Tensor>& in) {
    return self_attention_distillation(in[0], in[1], bias ? in[2] : Tensor(), opt);
  };
  oc.reference = [=](const std::vector<Values>& in) {
    return distill_reference(in[0], in[1], bias ? in[2] : Values{}, batch, t, c, o, opt);
  };
  return oc;
}

VKPOSE_OP_CASES(distillation) {
  DistillationOptions floor_mode;
  floor_mode.ceil_mode = false;
  DistillationOptions paper_stride3{3, 3};
  DistillationOptions informer_window{3, 2, 1};  // kernel 3, stride 2, padding 1
  return {
      distill_case("T8_halves", 2, 8, 5, 5, {}),
      distill_case("T7_ceil", 2, 7, 5, 6, {}),
      distill_case("T7_floor", 1, 7, 5, 4, floor_mode),
      distill_case("T1", 2, 1, 3, 3, {}),
      distill_case("T9_stride3", 1, 9, 4, 4, paper_stride3),
      distill_case("T10_stride3_ceil", 1, 10, 4, 3, paper_stride3),
      distill_case("T7_k3_s2_pad1_no_bias", 2, 7, 3, 5, informer_window, false),
  };
}

TEST(distillation, ModuleParametersAndOutputShape) {
  Graph g(device(), Graph::Mode::Eager);
  SelfAttentionDistillation block(g, "encoder.distill0", 6);
  EXPECT_EQ(block.weight.shape(), (Shape{6, 6, 3}));
  EXPECT_EQ(block.bias.shape(), (Shape{6}));
  EXPECT_EQ(block.weight.name(), "encoder.distill0.conv.weight");
  Tensor x = g.constant("x", {2, 11, 6}, random_floats(2 * 11 * 6, 3));
  EXPECT_EQ(block(x).shape(), (Shape{2, 6, 6}));  // ceil(11 / 2)
  SelfAttentionDistillation narrow(g, "narrow", 6, DistillationOptions{3, 3, 0, false}, 4);
  EXPECT_EQ(narrow(x).shape(), (Shape{2, 3, 4}));  // floor((11 - 3) / 3) + 1
  expect_error(
      [&] {
        block(g.constant("bad", {2, 11, 5}, std::vector<float>(110, 0.0f)));
      },
      {"self_attention_distillation", "'bad'", "[C_out, 5, 3]"});
}

}  // namespace
}  // namespace vkp::test
