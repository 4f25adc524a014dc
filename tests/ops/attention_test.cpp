// Fused scaled dot-product attention (softmax and sparsemax) and MultiheadAttention through the op harness,
// plus what the harness does not check: fully masked rows, argument errors, a compiled step's determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>

#include "layers/ops/attention.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "op_harness.h"
#include "reference/attention_ref.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// Key j of batch entry b is masked when (j + 2b) % 3 == 0: a third of the keys, differently per entry.
void key_padding_pattern(std::vector<float>& v, int64_t lk) {
  for (size_t i = 0; i < v.size(); ++i) v[i] = (int64_t(i) % lk + 2 * (int64_t(i) / lk)) % 3 == 0 ? 0.0f : 1.0f;
}

struct SdpaCase {
  std::string label;
  ref::AttentionDims dims;
  AttentionKind kind = AttentionKind::Softmax;
  float scale = 0.0f;
  bool key_mask = false;
  Shape mask_shape;            // additive mask (a differentiable input) when not empty
  bool mask_with_inf = false;  // every 4th mask entry -inf (a masked score)
  double lo = -1.0, hi = 1.0;
};

OpCase sdpa_case(const SdpaCase& s) {
  const auto& d = s.dims;
  OpCase c;
  c.name = std::string(s.kind == AttentionKind::Sparsemax ? "sparsemax_attention/" : "attention/") + s.label;
  c.input_shapes = {{d.batch, d.heads, d.lq, d.d}, {d.batch, d.heads, d.lk, d.d}, {d.batch, d.heads, d.lk, d.dv}};
  int key_mask_input = -1, mask_input = -1;
  if (s.key_mask) {
    key_mask_input = int(c.input_shapes.size());
    c.input_shapes.push_back({d.batch, d.lk});
    c.no_grad.push_back(key_mask_input);
  }
  if (!s.mask_shape.empty()) {
    mask_input = int(c.input_shapes.size());
    c.input_shapes.push_back(s.mask_shape);
  }
  c.adjust_input = [=](int index, std::vector<float>& v) {
    if (index == key_mask_input) key_padding_pattern(v, d.lk);
    if (index == mask_input && s.mask_with_inf)
      for (size_t i = 0; i < v.size(); i += 4) v[i] = -INFINITY;
  };
  c.build = [=](Graph&, const std::vector<Tensor>& x) {
    AttentionOptions opts;
    opts.scale = s.scale;
    opts.kind = s.kind;
    if (key_mask_input >= 0) opts.key_padding_mask = x[size_t(key_mask_input)];
    if (mask_input >= 0) opts.additive_mask = x[size_t(mask_input)];
    return scaled_dot_product_attention(x[0], x[1], x[2], opts);
  };
  double scale = s.scale != 0.0f ? double(s.scale) : 1.0 / std::sqrt(double(d.d));
  c.reference = [=](const std::vector<Values>& x) {
    const Values* key_keep = key_mask_input >= 0 ? &x[size_t(key_mask_input)] : nullptr;
    const Values* mask = mask_input >= 0 ? &x[size_t(mask_input)] : nullptr;
    return ref::attention(x[0], x[1], x[2], d, scale, s.kind == AttentionKind::Sparsemax, key_keep, mask, s.mask_shape);
  };
  c.lo = s.lo;
  c.hi = s.hi;
  return c;
}

// Inputs: query, then key and value unless self attention, then in_proj_weight, in_proj_bias,
// out_proj.weight, out_proj.bias; then the key-padding mask (no gradient) when `key_mask`. With `causal`
// the build adds a [Lq, Lk] mask of -inf above the diagonal, as a constant.
OpCase mha_case(const std::string& label, int64_t batch, int64_t lq, int64_t lk, int64_t embed, int64_t heads,
                bool self, bool key_mask, bool causal, AttentionKind kind = AttentionKind::Softmax) {
  OpCase c;
  c.name = "multihead_attention/" + label;
  c.input_shapes = {{batch, lq, embed}};
  if (!self) c.input_shapes.insert(c.input_shapes.end(), {{batch, lk, embed}, {batch, lk, embed}});
  int params = int(c.input_shapes.size());
  c.input_shapes.insert(c.input_shapes.end(), {{3 * embed, embed}, {3 * embed}, {embed, embed}, {embed}});
  int key_mask_input = -1;
  if (key_mask) {
    key_mask_input = int(c.input_shapes.size());
    c.input_shapes.push_back({batch, lk});
    c.no_grad.push_back(key_mask_input);
  }
  c.adjust_input = [=](int index, std::vector<float>& v) {
    if (index == key_mask_input) key_padding_pattern(v, lk);
  };
  Values causal_mask;
  for (int64_t i = 0; i < lq; ++i)
    for (int64_t j = 0; j < lk; ++j) causal_mask.push_back(j > i ? -INFINITY : 0.0);
  c.build = [=](Graph& g, const std::vector<Tensor>& x) {
    auto p = [&](int k) { return x[size_t(params + k)]; };
    MultiheadAttention mha(heads, p(0), p(1), p(2), p(3), kind);
    Tensor kpm = key_mask_input >= 0 ? x[size_t(key_mask_input)] : Tensor();
    Tensor mask = causal ? g.constant("causal", {lq, lk}, {causal_mask.begin(), causal_mask.end()}) : Tensor();
    return self ? mha(x[0], x[0], x[0], kpm, mask) : mha(x[0], x[1], x[2], kpm, mask);
  };
  c.reference = [=](const std::vector<Values>& x) {
    auto p = [&](int k) { return x[size_t(params + k)]; };
    const Values& key = self ? x[0] : x[1];
    const Values& value = self ? x[0] : x[2];
    return ref::multihead_attention(x[0], key, value, p(0), p(1), p(2), p(3), batch, lq, lk, embed, heads,
                                    kind == AttentionKind::Sparsemax,
                                    key_mask_input >= 0 ? &x[size_t(key_mask_input)] : nullptr,
                                    causal ? &causal_mask : nullptr, causal ? Shape{lq, lk} : Shape{});
  };
  return c;
}

VKPOSE_OP_CASES(attention) {
  using K = AttentionKind;
  std::vector<OpCase> cases;
  // label, {B, H, Lq, Lk, D, Dv}
  // One key: its weight is 1 whatever the query and the key, so only the value has a gradient.
  cases.push_back(sdpa_case({"b1_h1_q1_k1_d5", {1, 1, 1, 1, 5, 5}}));
  cases.back().no_grad = {0, 1};
  cases.push_back(sdpa_case({"b1_h1_q7_k5_d5", {1, 1, 7, 5, 5, 5}}));
  cases.push_back(sdpa_case({"b2_h3_q5_k7_d16", {2, 3, 5, 7, 16, 16}}));
  cases.push_back(sdpa_case({"b2_h3_q4_k6_d5_dv3", {2, 3, 4, 6, 5, 3}}));
  // Lk = 197 (ViT's token count): 12 full key tiles of 16 and a partial one.
  cases.push_back(sdpa_case({"b1_h1_q3_k197_d5_dv4", {1, 1, 3, 197, 5, 4}}));
  // Lq = 37: a full and a partial query block of 32.
  cases.push_back(sdpa_case({"b1_h2_q37_k3_d5", {1, 2, 37, 3, 5, 5}}));
  // Heads wider than the 128 registers: column chunks, and the per-row kernels on the GPU profile too.
  cases.push_back(sdpa_case({"b1_h1_q2_k3_d130_dv140", {1, 1, 2, 3, 130, 140}, K::Softmax, 0.2f}));
  cases.push_back(sdpa_case({"b1_h1_q2_k3_d5_dv260", {1, 1, 2, 3, 5, 260}}));
  cases.push_back(sdpa_case({"b1_h1_q2_k3_d260_dv3", {1, 1, 2, 3, 260, 3}, K::Softmax, 0.1f}));
  // Multiples of 8 load as 8-float blocks on the CPU profile, chunked too.
  cases.push_back(sdpa_case({"b1_h1_q3_k5_d8_dv136", {1, 1, 3, 5, 8, 136}}));
  cases.push_back(sdpa_case({"b1_h2_q3_k4_d136_dv264", {1, 2, 3, 4, 136, 264}, K::Softmax, 0.1f}));
  cases.push_back(sdpa_case({"scale0.7_b2_h1_q3_k4_d5", {2, 1, 3, 4, 5, 5}, K::Softmax, 0.7f}));
  cases.push_back(sdpa_case({"key_mask_b2_h3_q5_k7_d16", {2, 3, 5, 7, 16, 16}, K::Softmax, 0, true}));
  cases.push_back(sdpa_case({"mask_qk_b2_h3_q5_k7_d5", {2, 3, 5, 7, 5, 5}, K::Softmax, 0, false, {5, 7}}));
  cases.push_back(sdpa_case({"mask_bhqk_b2_h3_q5_k7_d5", {2, 3, 5, 7, 5, 5}, K::Softmax, 0, false, {6, 5, 7}}));
  cases.push_back(sdpa_case({"mask_b11k_b2_h3_q5_k7_d5", {2, 3, 5, 7, 5, 5}, K::Softmax, 0, false, {2, 1, 1, 7}}));
  cases.push_back(
      sdpa_case({"mask_inf_key_mask_b2_h1_q5_k7_d5", {2, 1, 5, 7, 5, 5}, K::Softmax, 0, true, {2, 1, 5, 7}, true}));
  // Head dimensions that are multiples of 8 up to 128 take the CPU profile's multirow kernels (softmax): rows not a
  // multiple of the 4 per lane (Lq = 37, Lk = 197, 13, 10), ViT's 64, 128, different D and Dv, both masks.
  cases.push_back(sdpa_case({"b1_h1_q3_k197_d8", {1, 1, 3, 197, 8, 8}}));
  cases.push_back(sdpa_case({"b1_h2_q37_k3_d8_dv16", {1, 2, 37, 3, 8, 16}}));
  cases.push_back(sdpa_case({"b1_h2_q11_k13_d64", {1, 2, 11, 13, 64, 64}, K::Softmax, 0.05f}));
  cases.push_back(sdpa_case({"b1_h1_q3_k5_d128_dv24", {1, 1, 3, 5, 128, 24}, K::Softmax, 0.05f}));
  cases.push_back(sdpa_case({"mask_bhqk_b2_h3_q5_k7_d8", {2, 3, 5, 7, 8, 8}, K::Softmax, 0, false, {6, 5, 7}}));
  cases.push_back(
      sdpa_case({"mask_inf_key_mask_b2_h1_q9_k10_d8", {2, 1, 9, 10, 8, 8}, K::Softmax, 0, true, {2, 1, 9, 10}, true}));
  // Sparsemax attention: inputs in [-2, 2] spread the scores enough for sparse supports.
  cases.push_back(sdpa_case({"b1_h1_q1_k1_d5", {1, 1, 1, 1, 5, 5}, K::Sparsemax}));
  cases.back().no_grad = {0, 1};  // one key, as above
  cases.push_back(sdpa_case({"b2_h3_q5_k7_d16", {2, 3, 5, 7, 16, 16}, K::Sparsemax, 0, false, {}, false, -2, 2}));
  cases.push_back(sdpa_case({"b2_h3_q4_k6_d5_dv3", {2, 3, 4, 6, 5, 3}, K::Sparsemax, 0, false, {}, false, -2, 2}));
  cases.push_back(sdpa_case({"b1_h1_q3_k197_d5_dv4", {1, 1, 3, 197, 5, 4}, K::Sparsemax, 0, false, {}, false, -2, 2}));
  cases.push_back(sdpa_case({"b1_h2_q37_k3_d5", {1, 2, 37, 3, 5, 5}, K::Sparsemax, 0, false, {}, false, -2, 2}));
  // Scale 0.1: with 0.5 both supports were one key, and the query and key gradients zero.
  cases.push_back(sdpa_case({"b1_h1_q2_k3_d130_dv140", {1, 1, 2, 3, 130, 140}, K::Sparsemax, 0.1f}));
  cases.push_back(sdpa_case({"b1_h1_q3_k5_d8_dv136", {1, 1, 3, 5, 8, 136}, K::Sparsemax, 0, false, {}, false, -2, 2}));
  cases.push_back(sdpa_case({"masks_b2_h3_q5_k7_d5", {2, 3, 5, 7, 5, 5}, K::Sparsemax, 0, true, {5, 7}, false, -2, 2}));
  // nn.MultiheadAttention: label, B, Lq, Lk, E, H, self, key mask, causal
  cases.push_back(mha_case("self_b2_l5_e6_h2", 2, 5, 5, 6, 2, true, false, false));
  cases.push_back(mha_case("self_causal_b1_l4_e4_h1", 1, 4, 4, 4, 1, true, false, true));
  cases.push_back(mha_case("cross_key_mask_b2_q3_k4_e6_h3", 2, 3, 4, 6, 3, false, true, false));
  cases.push_back(mha_case("cross_sparsemax_b2_q3_k5_e8_h2", 2, 3, 5, 8, 2, false, false, false, K::Sparsemax));
  return cases;
}

struct Result {
  std::vector<float> out, dq, dk, dv;
};

Result run_attention(const Shape& qs, const Shape& ks, const Shape& vs, AttentionKind kind,
                     const std::vector<float>& key_keep, const std::vector<float>& mask, const Shape& mask_shape) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor q = g.constant("q", qs, random_floats(size_t(numel(qs)), 1), true);
  Tensor k = g.constant("k", ks, random_floats(size_t(numel(ks)), 2), true);
  Tensor v = g.constant("v", vs, random_floats(size_t(numel(vs)), 3), true);
  AttentionOptions opts;
  opts.kind = kind;
  if (!key_keep.empty()) opts.key_padding_mask = g.constant("key_keep", {qs[0], ks[2]}, key_keep);
  if (!mask.empty()) opts.additive_mask = g.constant("mask", mask_shape, mask);
  Tensor y = scaled_dot_product_attention(q, k, v, opts);
  g.backward_from(y, g.constant("dy", y.shape(), random_floats(size_t(y.numel()), 4)));
  return {g.read(y), g.read(g.grad(q)), g.read(g.grad(k)), g.read(g.grad(v))};
}

void expect_all_finite(const std::vector<float>& v, const char* what) {
  for (size_t i = 0; i < v.size(); ++i) ASSERT_TRUE(std::isfinite(v[i])) << what << " " << i;
}

// Batch entry 1 has every key masked: its rows are zeros, not NaN, and pass no gradient; entry 0 is unaffected.
// Head dimension 8 checks the CPU profile's multirow kernels too.
TEST(attention, FullyMaskedRowsGiveZeros) {
  for (int64_t d : {4, 8})
  for (AttentionKind kind : {AttentionKind::Softmax, AttentionKind::Sparsemax}) {
    SCOPED_TRACE(fmt::format("{} d {}", kind == AttentionKind::Softmax ? "softmax" : "sparsemax", d));
    Shape qs = {2, 2, 3, d}, ks = {2, 2, 5, d};
    std::vector<float> keep = {1, 1, 0, 1, 1, 0, 0, 0, 0, 0};
    Result r = run_attention(qs, ks, ks, kind, keep, {}, {});
    for (auto* v : {&r.out, &r.dq, &r.dk, &r.dv}) expect_all_finite(*v, "value");
    size_t half_out = r.out.size() / 2, half_k = r.dk.size() / 2;
    for (size_t i = half_out; i < r.out.size(); ++i) EXPECT_EQ(r.out[i], 0.0f) << "output " << i;
    for (size_t i = half_out; i < r.dq.size(); ++i) EXPECT_EQ(r.dq[i], 0.0f) << "dq " << i;
    for (size_t i = half_k; i < r.dk.size(); ++i) EXPECT_EQ(r.dk[i], 0.0f) << "dk " << i;
    for (size_t i = half_k; i < r.dv.size(); ++i) EXPECT_EQ(r.dv[i], 0.0f) << "dv " << i;
    bool any_nonzero = false;
    for (size_t i = 0; i < half_out; ++i) any_nonzero |= r.out[i] != 0.0f;
    EXPECT_TRUE(any_nonzero);
  }
}

// The same through the additive mask: a query row whose mask is -inf everywhere outputs zeros.
TEST(attention, RowMaskedByAdditiveMaskGivesZeros) {
  for (AttentionKind kind : {AttentionKind::Softmax, AttentionKind::Sparsemax}) {
    Shape qs = {1, 1, 3, 4}, ks = {1, 1, 5, 4};
    std::vector<float> mask(15, 0.0f);
    for (size_t j = 5; j < 10; ++j) mask[j] = -INFINITY;  // query row 1
    Result r = run_attention(qs, ks, ks, kind, {}, mask, {3, 5});
    for (auto* v : {&r.out, &r.dq, &r.dk, &r.dv}) expect_all_finite(*v, "value");
    for (size_t c = 0; c < 4; ++c) {
      EXPECT_EQ(r.out[4 + c], 0.0f);
      EXPECT_EQ(r.dq[4 + c], 0.0f);
    }
  }
}

TEST(attention, ShapeMismatchNamesTheOpAndBothShapes) {
  Graph g(device(), Graph::Mode::Eager);
  auto t = [&](const Shape& s) { return g.constant("t", s, std::vector<float>(size_t(numel(s)), 0.0f)); };
  Tensor q = t({1, 2, 3, 4});
  const std::string op = "scaled_dot_product_attention";
  expect_error(
      [&] {
        scaled_dot_product_attention(q, t({1, 2, 5, 6}), t({1, 2, 5, 6}));
      },
      {op, "[1, 2, 3, 4]", "[1, 2, 5, 6]", "head dimension"});
  expect_error(
      [&] {
        scaled_dot_product_attention(q, t({1, 3, 5, 4}), t({1, 3, 5, 4}));
      },
      {op, "[1, 2, 3, 4]", "[1, 3, 5, 4]"});
  expect_error(
      [&] {
        scaled_dot_product_attention(q, t({1, 2, 5, 4}), t({1, 2, 6, 4}));
      },
      {op, "[1, 2, 5, 4]", "[1, 2, 6, 4]"});
  expect_error(
      [&] {
        scaled_dot_product_attention(t({2, 3, 4}), t({1, 2, 5, 4}), t({1, 2, 5, 4}));
      },
      {op, "[2, 3, 4]", "rank 4"});
  AttentionOptions bad_keys;
  bad_keys.key_padding_mask = t({1, 4});
  expect_error(
      [&] {
        scaled_dot_product_attention(q, t({1, 2, 5, 4}), t({1, 2, 5, 4}), bad_keys);
      },
      {op, "key_padding_mask", "[1, 4]", "[1, 5]"});
  AttentionOptions bad_mask;
  bad_mask.additive_mask = t({3, 4});
  expect_error(
      [&] {
        scaled_dot_product_attention(q, t({1, 2, 5, 4}), t({1, 2, 5, 4}), bad_mask);
      },
      {op, "additive_mask", "[3, 4]", "[1, 2, 3, 5]"});
}

TEST(MultiheadAttention, DeclaresPyTorchParametersAndChecksShapes) {
  Graph g(device(), Graph::Mode::Eager);
  MultiheadAttention mha(g, "encoder.attn", 8, 2);
  EXPECT_EQ(mha.in_proj_weight.name(), "encoder.attn.in_proj_weight");
  EXPECT_EQ(mha.in_proj_weight.shape(), (Shape{24, 8}));
  EXPECT_EQ(mha.in_proj_bias.shape(), (Shape{24}));
  EXPECT_EQ(mha.out_proj_weight.name(), "encoder.attn.out_proj.weight");
  EXPECT_EQ(mha.out_proj_bias.name(), "encoder.attn.out_proj.bias");
  Tensor x = g.constant("x", {2, 3, 8}, random_floats(48, 9));
  std::vector<float> y = g.read(mha(x, x, x));
  EXPECT_EQ(y.size(), 48u);
  expect_all_finite(y, "y");
  expect_error([&] { MultiheadAttention(g, "bad", 10, 3); }, {"bad", "10", "3"});
  expect_error(
      [&] {
        mha(x, g.constant("k", {2, 3, 6}, std::vector<float>(36, 0.0f)), x);
      },
      {"multihead_attention", "[2, 3, 6]", "[2, 3, 8]"});
}

// A captured training step through self attention with a key-padding mask: the loss matches the float64
// reference, and replays give bit-identical parameter gradients (no atomics anywhere).
TEST(MultiheadAttention, CompiledStepIsDeterministic) {
  for (AttentionKind kind : {AttentionKind::Softmax, AttentionKind::Sparsemax}) {
    SCOPED_TRACE(kind == AttentionKind::Softmax ? "softmax" : "sparsemax");
    auto store = std::make_shared<ParameterStore>(11);
    Graph g(device(), Graph::Mode::Capture, store);
    MultiheadAttention mha(g, "attn", 8, 2, true, kind);
    Tensor x = g.input("x", {2, 6, 8});
    std::vector<float> keep = {1, 1, 1, 1, 0, 0, 1, 0, 1, 1, 1, 1};
    Tensor kpm = g.constant("key_keep", {2, 6}, keep);
    Tensor y = mha(x, x, x, kpm);
    Tensor loss = sum(mul(y, y));
    g.backward(loss);
    CompiledStep step = g.compile();
    std::vector<float> xs = random_floats(96, 12, -2.0, 2.0);
    step.upload("x", xs);

    auto grads = [&] {
      step.run();
      std::vector<std::vector<float>> out;
      for (int p = 0; p < 4; ++p) out.push_back(store->read_grads(p));
      return out;
    };
    auto first = grads();
    float loss_value = step.read_scalar(loss);
    auto second = grads();
    for (size_t p = 0; p < first.size(); ++p) {
      ASSERT_EQ(first[p].size(), second[p].size());
      EXPECT_EQ(std::memcmp(first[p].data(), second[p].data(), first[p].size() * 4), 0) << "parameter " << p;
      expect_all_finite(first[p], "grad");
    }
    // Declaration order: in_proj_weight, out_proj.weight, in_proj_bias, out_proj.bias.
    auto val = [&](int p) { return to_double(store->read_values(p)); };
    Values keep_d = to_double(keep);
    Values want = ref::multihead_attention(to_double(xs), to_double(xs), to_double(xs), val(0), val(2), val(1), val(3),
                                           2, 6, 6, 8, 2, kind == AttentionKind::Sparsemax, &keep_d);
    double want_loss = 0;
    for (double w : want) want_loss += w * w;
    EXPECT_NEAR(loss_value, want_loss, 1e-4 * (1 + std::abs(want_loss)));
  }
}

}  // namespace
}  // namespace vkp::test
