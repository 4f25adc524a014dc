// STPose token sparsification (the STPose paper's eq. 3) and the encoder cross-layer connection, against float64 CPU
// references written here: top-k selection order (score descending, ties to the lower index, NaN last), unkept
// tokens bit-exactly unchanged, kept tokens = the layer applied to them, and central finite differences through
// the whole block (scoring network included) for both score relaxations.
#include "layers/token_sparsification.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include "layers/ops/reduce.h"
#include "layers/ops/eltwise.h"
#include "module_check.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// Indices of one row, best first: score descending, ties to the lower index, NaN as -inf.
std::vector<int> top_order(const std::vector<double>& s) {
  auto key = [](double v) { return std::isnan(v) ? -INFINITY : v; };
  std::vector<int> order(s.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return key(s[size_t(a)]) > key(s[size_t(b)]); });
  return order;
}

TEST(TokenSparsification, TopKMatchesReferenceWithTiesAndNaN) {
  Graph g(device(), Graph::Mode::Eager);
  const int64_t n = 3, s = 37;
  std::vector<float> v = random_floats(size_t(n * s), 5);
  for (float& x : v) x = std::round(x * 3.0f) / 3.0f;  // few levels: many ties
  v[4] = NAN;
  v[s + 7] = -0.0f;
  v[s + 8] = 0.0f;
  Tensor scores = g.constant("scores", {n, s}, v);
  for (int64_t k : {int64_t(1), int64_t(9), s}) {
    SCOPED_TRACE(k);
    TokenSelection sel = select_top_tokens(scores, k);
    std::vector<int32_t> index = g.read_int(sel.index), inverse = g.read_int(sel.inverse);
    std::vector<int32_t> want_index, want_inverse(size_t(n * s), -1);
    for (int64_t b = 0; b < n; ++b) {
      std::vector<double> row(v.begin() + b * s, v.begin() + (b + 1) * s);
      std::vector<int> order = top_order(row);
      for (int64_t r = 0; r < k; ++r) {
        want_index.push_back(int32_t(b * s + order[size_t(r)]));
        want_inverse[size_t(b * s + order[size_t(r)])] = int32_t(b * k + r);
      }
    }
    EXPECT_EQ(index, want_index);
    EXPECT_EQ(inverse, want_inverse);
  }
}

TEST(TokenSparsification, RejectsBadArguments) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor scores = g.constant("scores", {2, 5}, std::vector<float>(10, 0.0f));
  expect_error([&] { select_top_tokens(scores, 6); }, {"select_top_tokens", "k = 6", "scores"});
  expect_error([&] { select_top_tokens(g.constant("s3", {1, 2, 5}, std::vector<float>(10)), 1); }, {"[N, S]", "s3"});
  TokenSparsification tas(g, "tas", {.d_model = 4});
  Tensor x = g.constant("x", {2, 5, 3}, std::vector<float>(30));
  expect_error([&] { tas(x, {}, [](const SelectedTokens& t) { return t.tokens; }); }, {"TokenSparsification", "'x'"});
  Tensor x4 = g.constant("x4", {2, 5, 4}, std::vector<float>(40));
  expect_error([&] { tas(x4, {}, [](const SelectedTokens& t) { return t.full; }); }, {"encoder layer returned"});
  expect_error([&] { TokenSparsification(g, "bad", {.d_model = 4, .keep_ratio = 0.0}); }, {"keep_ratio"});
}

// The block: N 2, S 11, C 6, k 40% (K 4), scorer hidden 5; the test layer
// u = tanh(W (t + p) + b) + 0.5 mean_s(full) uses the kept tokens, their gathered side input p and the full map.
constexpr int64_t kN = 2, kS = 11, kC = 6, kH = 5;
constexpr double kKeep = 0.4;

struct BlockRef {
  const ParamMap* p;
  const Values* x;
  const Values* pos;
  ScoreGradient mode;
  const Values* frozen_gate = nullptr;  // straight-through surrogate: gate = 1 + sigmoid(s) - frozen

  // Logits [N S].
  Values scores() const {
    const Values &w1 = p->at("tas.score.0.weight"), &b1 = p->at("tas.score.0.bias");
    const Values &w2 = p->at("tas.score.2.weight"), &b2 = p->at("tas.score.2.bias");
    Values s(size_t(kN * kS));
    for (int64_t r = 0; r < kN * kS; ++r) {
      double acc = b2[0];
      for (int64_t h = 0; h < kH; ++h) {
        double z = b1[size_t(h)];
        for (int64_t c = 0; c < kC; ++c) z += w1[size_t(h * kC + c)] * (*x)[size_t(r * kC + c)];
        acc += w2[size_t(h)] * std::max(z, 0.0);
      }
      s[size_t(r)] = acc;
    }
    return s;
  }
  static double sigmoid(double v) { return 1.0 / (1.0 + std::exp(-v)); }
  // Layer output for token row r of batch b.
  void layer(int64_t b, int64_t r, double* u) const {
    const Values &w = p->at("layer.weight"), &bias = p->at("layer.bias");
    for (int64_t o = 0; o < kC; ++o) {
      double z = bias[size_t(o)], m = 0;
      for (int64_t c = 0; c < kC; ++c)
        z += w[size_t(o * kC + c)] * ((*x)[size_t(r * kC + c)] + (*pos)[size_t(r * kC + c)]);
      for (int64_t t = 0; t < kS; ++t) m += (*x)[size_t((b * kS + t) * kC + o)];
      u[o] = std::tanh(z) + 0.5 * m / double(kS);
    }
  }
  Values operator()(std::vector<int64_t>* kept_rows = nullptr) const {
    Values s = scores(), y = *x;
    const int64_t k = 4;
    for (int64_t b = 0; b < kN; ++b) {
      std::vector<int> order = top_order(Values(s.begin() + b * kS, s.begin() + (b + 1) * kS));
      for (int64_t j = 0; j < k; ++j) {
        int64_t r = b * kS + order[size_t(j)];
        if (kept_rows) kept_rows->push_back(r);
        double u[kC];
        layer(b, r, u);
        double gate = 1.0;
        if (mode == ScoreGradient::SigmoidGate) gate = sigmoid(s[size_t(r)]);
        if (frozen_gate) gate = 1.0 + sigmoid(s[size_t(r)]) - (*frozen_gate)[size_t(r)];
        for (int64_t c = 0; c < kC; ++c) {
          double xv = (*x)[size_t(r * kC + c)];
          y[size_t(r * kC + c)] = xv + gate * (u[c] - xv);
        }
      }
    }
    return y;
  }
};

struct Block {
  Graph g{device(), Graph::Mode::Eager};
  TokenSparsification tas;
  Linear layer;
  ParamMap p;
  std::vector<float> xf, posf;
  Values xv, posv;
  Tensor x, pos, y, u;

  explicit Block(ScoreGradient mode)
      : tas(g, "tas", {.d_model = kC, .hidden = kH, .keep_ratio = kKeep, .score_gradient = mode}),
        layer(g, "layer", kC, kC) {
    p = randomize_parameters(g, 300);
    xf = random_floats(size_t(kN * kS * kC), 11);
    posf = random_floats(size_t(kN * kS * kC), 12);
    xv = to_double(xf);
    posv = to_double(posf);
    x = g.constant("x", {kN, kS, kC}, xf, true);
    pos = g.constant("pos", {kN, kS, kC}, posf, true);
    y = tas(x, {pos}, [&](const SelectedTokens& t) {
      Tensor h = layer(add(t.tokens, t.side[0]), Activation::Tanh);
      u = add(h, scale(mean(t.full, {1}, true), 0.5f));
      return u;
    });
  }
  BlockRef ref(ScoreGradient mode) { return {&p, &xv, &posv, mode}; }
};

// The K-th and (K+1)-th scores of every row must be apart, so that float rounding and finite-difference steps
// cannot change the selection.
void expect_selection_margin(const Values& s) {
  for (int64_t b = 0; b < kN; ++b) {
    Values row(s.begin() + b * kS, s.begin() + (b + 1) * kS);
    std::sort(row.begin(), row.end(), std::greater<>());
    ASSERT_GT(row[3] - row[4], 1e-3) << "batch " << b << ": the test's random scores are too close at the cut";
  }
}

TEST(TokenSparsification, ForwardKeepsUnselectedBitExactAndUpdatesSelected) {
  for (ScoreGradient mode : {ScoreGradient::StraightThrough, ScoreGradient::SigmoidGate}) {
    SCOPED_TRACE(int(mode));
    Block blk(mode);
    BlockRef r = blk.ref(mode);
    expect_selection_margin(r.scores());
    EXPECT_EQ(blk.tas.kept(kS), 4);
    std::vector<int64_t> kept;
    Values want = r(&kept);
    std::vector<float> got = blk.g.read(blk.y);
    std::vector<float> upd = blk.g.read(blk.u);
    size_t at = 0;
    EXPECT_LE(max_relative_error(got, want, &at), 1e-5) << "element " << at;
    std::vector<bool> is_kept(size_t(kN * kS), false);
    for (int64_t row : kept) is_kept[size_t(row)] = true;
    for (int64_t row = 0; row < kN * kS; ++row) {
      if (is_kept[size_t(row)]) continue;
      EXPECT_EQ(std::memcmp(&got[size_t(row * kC)], &blk.xf[size_t(row * kC)], kC * sizeof(float)), 0)
          << "unkept row " << row << " changed";
    }
    if (mode == ScoreGradient::StraightThrough) {
      for (size_t j = 0; j < kept.size(); ++j) {  // eq. 3: y_r = u_r exactly, u's rows in selection order
        EXPECT_EQ(std::memcmp(&got[size_t(kept[j] * kC)], &upd[j * kC], kC * sizeof(float)), 0)
            << "kept row " << kept[j] << " is not the layer's output";
      }
    }
  }
}

// SigmoidGate: the exact gradient of its forward, through scorer, gather, layer and merge.
TEST(TokenSparsification, SigmoidGateGradientsMatchFiniteDifferences) {
  Block blk(ScoreGradient::SigmoidGate);
  BlockRef r = blk.ref(ScoreGradient::SigmoidGate);
  expect_selection_margin(r.scores());
  std::vector<float> w = random_floats(size_t(blk.y.numel()), 77);
  blk.g.backward_from(blk.y, blk.g.constant("dy", blk.y.shape(), w));
  auto objective = [&] { return weighted_sum(r(), w); };
  expect_gradient(blk.g, blk.x, blk.xv, objective, "x");
  expect_gradient(blk.g, blk.pos, blk.posv, objective, "pos");
  for (Tensor t : blk.g.parameter_tensors()) expect_gradient(blk.g, t, blk.p[t.name()], objective, t.name());
}

// StraightThrough: the gradient of the surrogate y_r = x_r + (1 + sigmoid(s_r) - sigmoid(s_r)|frozen) (u_r - x_r)
// (value eq. 3), the frozen sigmoids taken at the unperturbed point.
TEST(TokenSparsification, StraightThroughGradientsMatchFiniteDifferencesOfSurrogate) {
  Block blk(ScoreGradient::StraightThrough);
  BlockRef r = blk.ref(ScoreGradient::StraightThrough);
  Values s0 = r.scores();
  expect_selection_margin(s0);
  Values frozen(s0.size());
  for (size_t i = 0; i < s0.size(); ++i) frozen[i] = BlockRef::sigmoid(s0[i]);
  r.frozen_gate = &frozen;
  std::vector<float> w = random_floats(size_t(blk.y.numel()), 78);
  blk.g.backward_from(blk.y, blk.g.constant("dy", blk.y.shape(), w));
  auto objective = [&] { return weighted_sum(r(), w); };
  expect_gradient(blk.g, blk.x, blk.xv, objective, "x");
  expect_gradient(blk.g, blk.pos, blk.posv, objective, "pos");
  for (Tensor t : blk.g.parameter_tensors()) expect_gradient(blk.g, t, blk.p[t.name()], objective, t.name());
}

TEST(TokenSparsification, NoneModeGivesScorerNoGradient) {
  Block blk(ScoreGradient::None);
  std::vector<float> w = random_floats(size_t(blk.y.numel()), 79);
  blk.g.backward_from(blk.y, blk.g.constant("dy", blk.y.shape(), w));
  Tensor gw = blk.g.grad(blk.tas.score_hidden.weight);
  if (gw.valid()) {
    for (float v : blk.g.read(gw)) EXPECT_EQ(v, 0.0f);
  }
  EXPECT_TRUE(blk.g.grad(blk.layer.weight).valid());
}

TEST(EncoderCrossLayer, FusionForwardAndGradients) {
  Graph g(device(), Graph::Mode::Eager);
  const int64_t n = 2, s = 5, c = 3;
  EncoderCrossLayer sum(g, "sum", c), lin(g, "ecn", c, CrossLayerFusion::ConcatLinear);
  ParamMap p = randomize_parameters(g, 400);
  std::vector<float> af = random_floats(size_t(n * s * c), 21), bf = random_floats(size_t(n * s * c), 22);
  Values av = to_double(af), bv = to_double(bf);
  Tensor a = g.constant("a", {n, s, c}, af, true), b = g.constant("b", {n, s, c}, bf, true);
  std::vector<float> ys = g.read(sum(a, b));
  for (size_t i = 0; i < ys.size(); ++i) EXPECT_EQ(ys[i], af[i] + bf[i]);
  Tensor y = lin(a, b);
  auto reference = [&] {
    const Values &wt = p.at("ecn.weight"), &bias = p.at("ecn.bias");
    Values out(size_t(n * s * c));
    for (int64_t r = 0; r < n * s; ++r)
      for (int64_t o = 0; o < c; ++o) {
        double z = bias[size_t(o)];
        for (int64_t i = 0; i < c; ++i)
          z += wt[size_t(o * 2 * c + i)] * av[size_t(r * c + i)] + wt[size_t(o * 2 * c + c + i)] * bv[size_t(r * c + i)];
        out[size_t(r * c + o)] = z;
      }
    return out;
  };
  EXPECT_LE(max_relative_error(g.read(y), reference()), 1e-5);
  std::vector<float> w = random_floats(size_t(y.numel()), 23);
  g.backward_from(y, g.constant("dy", y.shape(), w));
  auto objective = [&] { return weighted_sum(reference(), w); };
  expect_gradient(g, a, av, objective, "a_i");
  expect_gradient(g, b, bv, objective, "a_i+2");
  expect_gradient(g, lin.proj->weight, p["ecn.weight"], objective, "weight");
  expect_gradient(g, lin.proj->bias, p["ecn.bias"], objective, "bias");
}

// Five encoders l = 1..5, encoder l: tanh(alpha_l x + beta_l); encoder l >= 3 takes a_{l-3} + a_{l-1}.
TEST(EncoderCrossLayer, StackWiresFusionFromTheThirdEncoder) {
  Graph g(device(), Graph::Mode::Eager);
  const int64_t count = 2 * 3 * 2;
  std::vector<float> xf = random_floats(size_t(count), 31);
  Values xv = to_double(xf);
  Tensor x = g.constant("x", {2, 3, 2}, xf, true);
  std::vector<EncoderCrossLayer> ecn;
  for (int i = 0; i < 3; ++i) ecn.emplace_back(g, "ecn" + std::to_string(i), 2);
  std::vector<std::function<Tensor(Tensor)>> layers;
  auto alpha = [](int l) { return 0.9f - 0.1f * float(l); };
  auto beta = [](int l) { return 0.05f * float(l); };
  for (int l = 1; l <= 5; ++l) layers.push_back([=](Tensor t) { return tanh(scale(t, alpha(l), beta(l))); });
  std::vector<Tensor> outs = encoder_stack_with_ecn(x, layers, {&ecn[0], &ecn[1], &ecn[2]});
  ASSERT_EQ(outs.size(), 5u);
  auto reference = [&] {
    std::vector<Values> a = {xv};
    for (int l = 1; l <= 5; ++l) {
      Values in = a[size_t(l - 1)];
      if (l >= 3)
        for (size_t i = 0; i < in.size(); ++i) in[i] += a[size_t(l - 3)][i];
      for (double& v : in) v = std::tanh(double(alpha(l)) * v + double(beta(l)));
      a.push_back(in);
    }
    return a;
  };
  std::vector<Values> want = reference();
  for (int l = 1; l <= 5; ++l) EXPECT_LE(max_relative_error(g.read(outs[size_t(l - 1)]), want[size_t(l)]), 1e-5) << l;
  std::vector<float> w = random_floats(size_t(count), 32);
  g.backward_from(outs.back(), g.constant("dy", outs.back().shape(), w));
  expect_gradient(g, x, xv, [&] { return weighted_sum(reference().back(), w); }, "x0");
  expect_error([&] { encoder_stack_with_ecn(x, layers, {&ecn[0]}); }, {"encoder_stack_with_ecn", "1 fusions"});
}

}  // namespace
}  // namespace vkp::test
