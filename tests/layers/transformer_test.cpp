// TransformerEncoderLayer and TransformerDecoderLayer: forward against the float64 reference (pre- and post-norm,
// ReLU and GELU, key-padding and additive masks, DETR positions, odd sizes: 7 tokens, width 12, 3 heads of 4),
// gradients of inputs, positions and every parameter against central differences, PyTorch's parameter names,
// dropout only while training, and errors that name the layer.
#include "layers/transformer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "layers/module_check.h"
#include "reference/transformer_ref.h"
#include "test_support.h"

namespace vkp::test {
namespace {

struct LayerCase {
  std::string label;
  int64_t batch = 2, len = 7, memory_len = 5, d_model = 12, nhead = 3, ff = 20;
  Activation act = Activation::ReLU;
  bool norm_first = false;
  bool key_mask = false;   // encoder: src_key_padding_mask; decoder: memory_key_padding_mask
  bool attn_mask = false;  // encoder: an additive [L, L] mask with some -inf; decoder: a causal tgt_mask
  bool pos = false;        // encoder: pos; decoder: query_pos and pos
};

TransformerLayerConfig layer_config(const LayerCase& c) {
  TransformerLayerConfig cfg;
  cfg.d_model = c.d_model;
  cfg.nhead = c.nhead;
  cfg.dim_feedforward = c.ff;
  cfg.dropout = 0.0f;
  cfg.activation = c.act;
  cfg.norm_first = c.norm_first;
  return cfg;
}

ref::LayerDims ref_dims(const LayerCase& c) {
  return {c.batch, c.d_model, c.nhead, c.ff, c.act == Activation::GELU, c.norm_first, 1e-5};
}

// Key j of batch entry b is padded when (j + 2b) % 3 == 0: a third of the keys, differently per entry.
std::vector<float> key_keep_pattern(int64_t batch, int64_t len) {
  std::vector<float> v(size_t(batch * len));
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t j = 0; j < len; ++j) v[size_t(b * len + j)] = (j + 2 * b) % 3 == 0 ? 0.0f : 1.0f;
  return v;
}

// Random scores in [-1, 1] with every 5th entry -inf (never a whole row).
std::vector<float> additive_mask(int64_t lq, int64_t lk, uint64_t seed) {
  std::vector<float> m = random_floats(size_t(lq * lk), seed);
  for (size_t i = 0; i < m.size(); i += 5) m[i] = -INFINITY;
  return m;
}

std::vector<float> causal_mask(int64_t len) {
  std::vector<float> m(size_t(len * len));
  for (int64_t i = 0; i < len; ++i)
    for (int64_t j = 0; j < len; ++j) m[size_t(i * len + j)] = j > i ? -INFINITY : 0.0f;
  return m;
}

// A differentiable [shape] constant and its float64 copy.
struct Input {
  Tensor t;
  Values v;
};
Input make_input(Graph& g, const std::string& name, const Shape& shape, uint64_t seed, bool requires_grad = true) {
  std::vector<float> data = random_floats(size_t(numel(shape)), seed);
  return {g.constant(name, shape, data, requires_grad), to_double(data)};
}

void check_encoder(const LayerCase& c, bool check_grads) {
  SCOPED_TRACE(c.label);
  Graph g(device(), Graph::Mode::Eager);
  TransformerEncoderLayer layer(g, "enc", layer_config(c));
  ParamMap p = randomize_parameters(g, 100);
  Shape seq = {c.batch, c.len, c.d_model};
  Input src = make_input(g, "src", seq, 1), pos;
  EncoderLayerInputs in;
  ref::AttentionInputs ra;
  Values keep, mask;
  if (c.pos) in.pos = (pos = make_input(g, "pos", seq, 2)).t;
  if (c.key_mask) {
    std::vector<float> k = key_keep_pattern(c.batch, c.len);
    in.key_padding_mask = g.constant("keep", {c.batch, c.len}, k);
    keep = to_double(k);
    ra.key_keep = &keep;
  }
  if (c.attn_mask) {
    std::vector<float> m = additive_mask(c.len, c.len, 3);
    in.attn_mask = g.constant("mask", {c.len, c.len}, m);
    mask = to_double(m);
    ra.mask = &mask;
    ra.mask_shape = {c.len, c.len};
  }
  Tensor y = layer(src.t, in);
  auto reference = [&] { return ref::encoder_layer(p, "enc", src.v, c.len, ref_dims(c), pos.v, ra); };
  size_t at = 0;
  Values want = reference();
  std::vector<float> got = g.read(y);
  EXPECT_LE(max_relative_error(got, want, &at), 1e-4) << "output " << at << ": " << got[at] << " vs " << want[at];
  if (!check_grads) return;

  std::vector<float> w = random_floats(size_t(y.numel()), 77);
  g.backward_from(y, g.constant("dy", y.shape(), w));
  auto objective = [&] { return weighted_sum(reference(), w); };
  expect_gradient(g, src.t, src.v, objective, "src");
  if (c.pos) expect_gradient(g, pos.t, pos.v, objective, "pos");
  for (Tensor t : g.parameter_tensors()) expect_gradient(g, t, p[t.name()], objective, t.name());
}

void check_decoder(const LayerCase& c, bool check_grads) {
  SCOPED_TRACE(c.label);
  Graph g(device(), Graph::Mode::Eager);
  TransformerDecoderLayer layer(g, "dec", layer_config(c));
  ParamMap p = randomize_parameters(g, 200);
  Shape tgt_shape = {c.batch, c.len, c.d_model}, memory_shape = {c.batch, c.memory_len, c.d_model};
  Input tgt = make_input(g, "tgt", tgt_shape, 1), memory = make_input(g, "memory", memory_shape, 2);
  Input query_pos, pos;
  DecoderLayerInputs in;
  ref::AttentionInputs self_inputs, cross_inputs;
  Values keep, mask;
  if (c.pos) {
    in.query_pos = (query_pos = make_input(g, "query_pos", tgt_shape, 3)).t;
    in.pos = (pos = make_input(g, "pos", memory_shape, 4)).t;
  }
  if (c.key_mask) {
    std::vector<float> k = key_keep_pattern(c.batch, c.memory_len);
    in.memory_key_padding_mask = g.constant("keep", {c.batch, c.memory_len}, k);
    keep = to_double(k);
    cross_inputs.key_keep = &keep;
  }
  if (c.attn_mask) {
    std::vector<float> m = causal_mask(c.len);
    in.tgt_mask = g.constant("causal", {c.len, c.len}, m);
    mask = to_double(m);
    self_inputs.mask = &mask;
    self_inputs.mask_shape = {c.len, c.len};
  }
  Tensor y = layer(tgt.t, memory.t, in);
  auto reference = [&] {
    return ref::decoder_layer(p, "dec", tgt.v, memory.v, c.len, c.memory_len, ref_dims(c), query_pos.v, pos.v,
                              self_inputs, cross_inputs);
  };
  size_t at = 0;
  Values want = reference();
  std::vector<float> got = g.read(y);
  EXPECT_LE(max_relative_error(got, want, &at), 1e-4) << "output " << at << ": " << got[at] << " vs " << want[at];
  if (!check_grads) return;

  std::vector<float> w = random_floats(size_t(y.numel()), 78);
  g.backward_from(y, g.constant("dy", y.shape(), w));
  auto objective = [&] { return weighted_sum(reference(), w); };
  expect_gradient(g, tgt.t, tgt.v, objective, "tgt");
  expect_gradient(g, memory.t, memory.v, objective, "memory");
  if (c.pos) {
    expect_gradient(g, query_pos.t, query_pos.v, objective, "query_pos");
    expect_gradient(g, pos.t, pos.v, objective, "pos");
  }
  for (Tensor t : g.parameter_tensors()) expect_gradient(g, t, p[t.name()], objective, t.name());
}

const auto kGelu = Activation::GELU;

TEST(TransformerEncoderLayer, ForwardMatchesReference) {
  check_encoder({.label = "post_norm_relu"}, false);
  check_encoder(
      {.label = "pre_norm_gelu_key_mask_pos", .act = kGelu, .norm_first = true, .key_mask = true, .pos = true}, false);
  check_encoder({.label = "post_norm_gelu_masks", .act = kGelu, .key_mask = true, .attn_mask = true}, false);
  check_encoder(
      {.label = "pre_norm_b1_l1_e8_h1", .batch = 1, .len = 1, .d_model = 8, .nhead = 1, .ff = 5, .norm_first = true},
      false);
  check_encoder({.label = "pre_norm_b3_l13_e16_h2",
                 .batch = 3,
                 .len = 13,
                 .d_model = 16,
                 .nhead = 2,
                 .ff = 24,
                 .act = kGelu,
                 .norm_first = true,
                 .attn_mask = true},
                false);
}

TEST(TransformerEncoderLayer, GradientsMatchFiniteDifferences) {
  check_encoder({.label = "post_norm_relu_key_mask_pos", .key_mask = true, .pos = true}, true);
  // Heads of 8 take the CPU profile's multirow attention kernels, heads of 4 the per-row ones.
  check_encoder({.label = "pre_norm_gelu_attn_mask_e16_h2",
                 .d_model = 16,
                 .nhead = 2,
                 .act = kGelu,
                 .norm_first = true,
                 .attn_mask = true},
                true);
}

TEST(TransformerDecoderLayer, ForwardMatchesReference) {
  check_decoder({.label = "post_norm_relu"}, false);
  check_decoder({.label = "post_norm_relu_all_inputs", .key_mask = true, .attn_mask = true, .pos = true}, false);
  check_decoder({.label = "pre_norm_gelu_all_inputs",
                 .act = kGelu,
                 .norm_first = true,
                 .key_mask = true,
                 .attn_mask = true,
                 .pos = true},
                false);
  check_decoder(
      {.label = "pre_norm_b1_lt1_lm9", .batch = 1, .len = 1, .memory_len = 9, .act = kGelu, .norm_first = true}, false);
}

TEST(TransformerDecoderLayer, GradientsMatchFiniteDifferences) {
  check_decoder({.label = "post_norm_relu_all_inputs", .key_mask = true, .attn_mask = true, .pos = true}, true);
  check_decoder({.label = "pre_norm_gelu_e16_h2", .d_model = 16, .nhead = 2, .act = kGelu, .norm_first = true}, true);
}

std::set<std::string> parameter_names(const Graph& g, const std::string& prefix) {
  std::set<std::string> names;
  for (Tensor t : g.parameter_tensors()) names.insert(t.name().substr(prefix.size()));
  return names;
}

// The state_dict keys of nn.TransformerEncoderLayer / nn.TransformerDecoderLayer, with their shapes.
TEST(TransformerLayers, DeclarePyTorchParameterNames) {
  Graph g(device(), Graph::Mode::Capture);
  TransformerEncoderLayer enc(g, "encoder.layers.0", {.d_model = 12, .nhead = 3, .dim_feedforward = 20});
  std::set<std::string> want = {"self_attn.in_proj_weight",
                                "self_attn.in_proj_bias",
                                "self_attn.out_proj.weight",
                                "self_attn.out_proj.bias",
                                "linear1.weight",
                                "linear1.bias",
                                "linear2.weight",
                                "linear2.bias",
                                "norm1.weight",
                                "norm1.bias",
                                "norm2.weight",
                                "norm2.bias"};
  EXPECT_EQ(parameter_names(g, "encoder.layers.0."), want);
  EXPECT_EQ(enc.linear1.weight.shape(), (Shape{20, 12}));
  EXPECT_EQ(enc.linear2.weight.shape(), (Shape{12, 20}));
  EXPECT_EQ(enc.norm2.bias.shape(), (Shape{12}));

  Graph gd(device(), Graph::Mode::Capture);
  TransformerDecoderLayer dec(gd, "decoder.layers.1", {.d_model = 12, .nhead = 3, .dim_feedforward = 20});
  for (const char* extra :
       {"multihead_attn.in_proj_weight", "multihead_attn.in_proj_bias", "multihead_attn.out_proj.weight",
        "multihead_attn.out_proj.bias", "norm3.weight", "norm3.bias"})
    want.insert(extra);
  EXPECT_EQ(parameter_names(gd, "decoder.layers.1."), want);
  EXPECT_EQ(dec.multihead_attn.in_proj_weight.shape(), (Shape{36, 12}));
}

// Dropout is the identity in an evaluation graph (the output matches the dropout-free reference) and changes the
// output in a training graph.
TEST(TransformerEncoderLayer, DropoutOnlyWhileTraining) {
  LayerCase c{.label = "dropout", .act = kGelu, .norm_first = true};
  TransformerLayerConfig cfg = layer_config(c);
  cfg.dropout = 0.3f;
  Shape seq = {c.batch, c.len, c.d_model};
  std::vector<float> src = random_floats(size_t(numel(seq)), 1);
  std::vector<float> outputs[2];
  ParamMap p;
  for (bool training : {false, true}) {
    Graph g(device(), Graph::Mode::Eager);
    g.training = training;
    TransformerEncoderLayer layer(g, "enc", cfg);
    p = randomize_parameters(g, 100);
    outputs[training] = g.read(layer(g.constant("src", seq, src)));
  }
  Values want = ref::encoder_layer(p, "enc", to_double(src), c.len, ref_dims(c));
  EXPECT_LE(max_relative_error(outputs[0], want), 1e-4);
  EXPECT_GT(max_relative_error(outputs[1], want), 1e-2);
  for (float v : outputs[1]) ASSERT_TRUE(std::isfinite(v));
}

TEST(TransformerLayers, ErrorsNameTheLayer) {
  Graph g(device(), Graph::Mode::Eager);
  expect_error([&] { TransformerEncoderLayer(g, "enc.bad_heads", {.d_model = 10, .nhead = 3}); },
               {"enc.bad_heads", "10", "3"});
  expect_error(
      [&] { TransformerEncoderLayer(g, "enc.tanh", {.d_model = 8, .nhead = 2, .activation = Activation::Tanh}); },
      {"enc.tanh", "tanh"});
  TransformerEncoderLayer enc(g, "enc.ok", {.d_model = 8, .nhead = 2, .dim_feedforward = 16});
  Tensor wrong = g.constant("src", {2, 3, 6}, std::vector<float>(36, 0.0f));
  expect_error([&] { enc(wrong); }, {"enc.ok", "src", "[2, 3, 6]", "8"});
  TransformerDecoderLayer dec(g, "dec.ok", {.d_model = 8, .nhead = 2, .dim_feedforward = 16});
  Tensor tgt = g.constant("tgt", {2, 3, 8}, std::vector<float>(48, 0.0f));
  Tensor memory = g.constant("memory", {3, 4, 8}, std::vector<float>(96, 0.0f));
  expect_error([&] { dec(tgt, memory); }, {"dec.ok", "[3, 4, 8]", "[2, 3, 8]"});
}

}  // namespace
}  // namespace vkp::test
