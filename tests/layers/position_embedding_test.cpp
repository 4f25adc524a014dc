// Position embeddings and the class token: the sinusoidal tables against Vaswani's formula and DETR's
// PositionEmbeddingSine written out as its PyTorch code computes it, learned tables and the class token through
// forward and finite-difference gradients.
#include "layers/position_embedding.h"

#include <gtest/gtest.h>

#include <cmath>

#include "layers/module_check.h"
#include "reference/position_embedding_ref.h"
#include "test_support.h"

namespace vkp::test {
namespace {

TEST(SinePositionEmbedding, OneDimensionalTableIsVaswanis) {
  for (auto [length, channels] : {std::pair<int64_t, int64_t>{197, 384}, {9, 7}, {1, 1}}) {
    SCOPED_TRACE(fmt::format("{} x {}", length, channels));
    std::vector<float> got = sine_table_1d(length, channels);
    EXPECT_LE(max_relative_error(got, ref::sine_table_1d(length, channels)), 1e-6);
  }
  // By hand: position 1 is (sin 1, cos 1, sin(1 / 10000^(2/8)), ...) for 8 channels; position 0 is (0, 1, 0, 1 ...).
  std::vector<float> t = sine_table_1d(2, 8);
  EXPECT_FLOAT_EQ(t[0], 0.0f);
  EXPECT_FLOAT_EQ(t[1], 1.0f);
  EXPECT_FLOAT_EQ(t[8], float(std::sin(1.0)));
  EXPECT_FLOAT_EQ(t[9], float(std::cos(1.0)));
  EXPECT_FLOAT_EQ(t[10], float(std::sin(0.1)));  // 10000^(2/8) = 10
  EXPECT_FLOAT_EQ(t[13], float(std::cos(0.01)));

  Graph g(device(), Graph::Mode::Eager);
  Tensor pe = sine_position_embedding_1d(g, 5, 6);
  EXPECT_EQ(pe.shape(), (Shape{5, 6}));
  EXPECT_LE(max_relative_error(g.read(pe), ref::sine_table_1d(5, 6)), 1e-6);
  expect_error([] { sine_table_1d(0, 4); }, {"sine_position_embedding_1d", "length"});
}

TEST(SinePositionEmbedding, TwoDimensionalTableIsDetrs) {
  struct Case {
    int64_t h, w, c;
    SinePosition2dOptions o;
  };
  const double two_pi = 6.283185307179586;
  for (const Case& k : {Case{5, 7, 12, {}}, Case{5, 7, 12, {.normalize = true}},
                        Case{4, 3, 8, {.temperature = 20.0, .normalize = true, .offset = -0.5}},
                        Case{1, 1, 4, {.normalize = true}}, Case{3, 2, 6, {}}}) {
    SCOPED_TRACE(fmt::format("{}x{}x{} normalize {} offset {}", k.h, k.w, k.c, k.o.normalize, k.o.offset));
    Values chw = ref::detr_sine_2d(k.h, k.w, k.c, k.o.temperature, k.o.normalize, two_pi, k.o.offset);
    SinePosition2dOptions first = k.o;
    first.channels_first = true;
    EXPECT_LE(max_relative_error(sine_table_2d(k.h, k.w, k.c, first), chw), 1e-6);
    // The token layout is the same table as [H*W, C].
    Values tokens(chw.size());
    for (int64_t c = 0; c < k.c; ++c)
      for (int64_t i = 0; i < k.h * k.w; ++i) tokens[size_t(i * k.c + c)] = chw[size_t(c * k.h * k.w + i)];
    EXPECT_LE(max_relative_error(sine_table_2d(k.h, k.w, k.c, k.o), tokens), 1e-6);
  }
  Graph g(device(), Graph::Mode::Eager);
  EXPECT_EQ(sine_position_embedding_2d(g, 3, 4, 8).shape(), (Shape{12, 8}));
  EXPECT_EQ(sine_position_embedding_2d(g, 3, 4, 8, {.channels_first = true}).shape(), (Shape{8, 3, 4}));
  expect_error([] { sine_table_2d(3, 4, 7); }, {"sine_position_embedding_2d", "7", "even"});
}

TEST(LearnedPositionEmbedding, AddsLeadingRowsAndTrains) {
  Graph g(device(), Graph::Mode::Eager);
  LearnedPositionEmbedding pe(g, "pos_embed", 9, 5);
  ParamMap p = randomize_parameters(g, 5);
  std::vector<float> xf = random_floats(2 * 6 * 5, 1);
  Values x = to_double(xf);
  Tensor xt = g.constant("x", {2, 6, 5}, xf, true);
  Tensor y = pe(xt);
  Values& w = p["pos_embed"];
  auto reference = [&] {
    Values out(x);
    for (size_t i = 0; i < out.size(); ++i) out[i] += w[i % 30];
    return out;
  };
  EXPECT_LE(max_relative_error(g.read(y), reference()), 1e-6);
  std::vector<float> dy = random_floats(size_t(y.numel()), 2);
  g.backward_from(y, g.constant("dy", y.shape(), dy));
  auto objective = [&] { return weighted_sum(reference(), dy); };
  expect_gradient(g, xt, x, objective, "x");
  expect_gradient(g, pe.weight, w, objective, "pos_embed");  // rows 6..8 get zeros
  expect_error([&] { pe(g.constant("long", {1, 10, 5}, std::vector<float>(50, 0.0f))); }, {"pos_embed", "10", "9"});
}

TEST(LearnedPositionEmbedding2d, ConcatenatesColumnAndRowTables) {
  Graph g(device(), Graph::Mode::Eager);
  LearnedPositionEmbedding2d pe(g, "query_pos", 6, 8);
  ParamMap p = randomize_parameters(g, 7);
  Tensor y = pe(3, 5);
  ASSERT_EQ(y.shape(), (Shape{15, 8}));
  Values& rows = p["query_pos.row_embed"];
  Values& cols = p["query_pos.col_embed"];
  auto reference = [&] {
    Values out(15 * 8);
    for (int64_t r = 0; r < 3; ++r)
      for (int64_t c = 0; c < 5; ++c)
        for (int64_t k = 0; k < 4; ++k) {
          out[size_t((r * 5 + c) * 8 + k)] = cols[size_t(c * 4 + k)];
          out[size_t((r * 5 + c) * 8 + 4 + k)] = rows[size_t(r * 4 + k)];
        }
    return out;
  };
  EXPECT_LE(max_relative_error(g.read(y), reference()), 1e-6);
  std::vector<float> dy = random_floats(size_t(y.numel()), 3);
  g.backward_from(y, g.constant("dy", y.shape(), dy));
  auto objective = [&] { return weighted_sum(reference(), dy); };
  expect_gradient(g, pe.row_embed, rows, objective, "row_embed");
  expect_gradient(g, pe.col_embed, cols, objective, "col_embed");
}

TEST(ClsToken, PrependsTheLearnedTokenToEverySequence) {
  Graph g(device(), Graph::Mode::Eager);
  ClsToken cls(g, "cls_token", 5);
  EXPECT_EQ(cls.token.shape(), (Shape{1, 1, 5}));
  ParamMap p = randomize_parameters(g, 3);
  std::vector<float> xf = random_floats(3 * 4 * 5, 1);
  Values x = to_double(xf);
  Tensor xt = g.constant("x", {3, 4, 5}, xf, true);
  Tensor y = cls(xt);
  ASSERT_EQ(y.shape(), (Shape{3, 5, 5}));
  Values& token = p["cls_token"];
  auto reference = [&] {
    Values out;
    for (int64_t b = 0; b < 3; ++b) {
      out.insert(out.end(), token.begin(), token.end());
      out.insert(out.end(), x.begin() + b * 20, x.begin() + (b + 1) * 20);
    }
    return out;
  };
  EXPECT_LE(max_relative_error(g.read(y), reference()), 1e-6);
  std::vector<float> dy = random_floats(size_t(y.numel()), 2);
  g.backward_from(y, g.constant("dy", y.shape(), dy));
  auto objective = [&] { return weighted_sum(reference(), dy); };
  expect_gradient(g, xt, x, objective, "x");
  expect_gradient(g, cls.token, token, objective, "cls_token");
  expect_error([&] { cls(g.constant("bad", {2, 3}, std::vector<float>(6, 0.0f))); }, {"ClsToken", "[2, 3]"});
}

}  // namespace
}  // namespace vkp::test
