// Graph ops (cosine adjacency, normalized / rescaled Laplacians, Legendre and Chebyshev graph convolution) through
// the op harness, including gradients through a feature-dependent adjacency; the recurrences against the closed-form
// polynomials evaluated on the Laplacian's eigen-decomposition (issue 11's acceptance check); argument errors; and the
// GraphPolyConv module in a compiled step against eager mode.
#include "layers/ops/graph.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "layers/graph_conv.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "op_harness.h"
#include "reference/graph_ref.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

using Kind = GraphPolynomial;

// Leading dimensions of `s` but the last two, multiplied.
int64_t batch_of(const Shape& s) { return numel(s) / (s[s.size() - 1] * s[s.size() - 2]); }

OpCase adjacency_case(Shape x, float eps, bool zero_row = false) {
  OpCase c;
  c.name = "cosine_adjacency/" + shape_str(x) + (zero_row ? "_zero_row" : "") + (eps != 1e-6f ? "_eps" : "");
  c.input_shapes = {x};
  c.build = [eps](Graph&, const std::vector<Tensor>& in) { return cosine_adjacency(in[0], eps); };
  int64_t n = x[x.size() - 2], ch = x.back(), batch = batch_of(x);
  c.reference = [=](const std::vector<Values>& in) { return ref::cosine_adjacency(in[0], batch, n, ch, eps); };
  if (zero_row) {
    // Node 1 has no features: its row is eps everywhere; the clamped norm makes its gradient meaningless to
    // central differences, so forward only.
    c.adjust_input = [ch](int, std::vector<float>& v) {
      for (int64_t k = 0; k < ch; ++k) v[size_t(ch + k)] = 0.0f;
    };
    c.check_grad = false;
  }
  return c;
}

// Laplacians of positive (not symmetric) matrices, so every degree is positive.
OpCase laplacian_case(const std::string& op, Shape a, float lambda_max) {
  OpCase c;
  c.name = op + "/" + shape_str(a) + (lambda_max != 2.0f ? "_lambda" + std::to_string(int(lambda_max * 10)) : "");
  c.input_shapes = {a};
  int64_t n = a.back(), batch = batch_of(a);
  if (op == "normalized_laplacian") {
    c.build = [](Graph&, const std::vector<Tensor>& in) { return normalized_laplacian(in[0]); };
    c.reference = [=](const std::vector<Values>& in) { return ref::laplacian(in[0], batch, n); };
  } else if (op == "rescaled_normalized_laplacian") {
    c.build = [=](Graph&, const std::vector<Tensor>& in) { return rescaled_normalized_laplacian(in[0], lambda_max); };
    c.reference = [=](const std::vector<Values>& in) {
      return ref::rescaled(ref::laplacian(in[0], batch, n), n, lambda_max);
    };
  } else {  // rescaled_laplacian of any matrix
    c.build = [=](Graph&, const std::vector<Tensor>& in) { return rescaled_laplacian(in[0], lambda_max); };
    c.reference = [=](const std::vector<Values>& in) { return ref::rescaled(in[0], n, lambda_max); };
  }
  c.lo = 0.05;
  c.hi = 1.0;
  return c;
}

// graph_poly_conv over a given L~ (entries in [-0.3, 0.3]); lt_shape [B, N, N] or a shared [N, N].
OpCase poly_conv_case(Kind kind, Shape lt_shape, Shape x, int order, int64_t c_out, bool bias = true) {
  OpCase c;
  c.name = std::string("graph_poly_conv/") + graph_polynomial_name(kind) + "_K" + std::to_string(order) + "_" +
           shape_str(lt_shape) + shape_str(x) + (bias ? "" : "_no_bias");
  int64_t n = x[1], c_in = x[2], batch = x[0];
  c.input_shapes = {lt_shape, x, {order + 1, c_in, c_out}};
  if (bias) c.input_shapes.push_back({c_out});
  c.build = [=](Graph&, const std::vector<Tensor>& in) {
    return graph_poly_conv(in[0], in[1], in[2], bias ? in[3] : Tensor(), kind);
  };
  bool lt_batched = lt_shape.size() == 3;
  c.reference = [=](const std::vector<Values>& in) {
    auto p = ref::poly_basis(in[0], lt_batched, in[1], batch, n, c_in, order, kind);
    return ref::poly_combine(p, in[2], bias ? in[3] : Values{}, batch * n, c_in, c_out);
  };
  c.adjust_input = [](int index, std::vector<float>& v) {
    if (index == 0)
      for (float& e : v) e *= 0.3f;
  };
  if (order == 0) c.no_grad = {0};  // y = X W_0 + b does not read L~
  return c;
}

// The stacked basis alone; `no_grad` leaves L~ (0) or the signal (1) without a gradient, so the backward skips dL~
// or dP_0.
OpCase basis_case(Kind kind, Shape lt_shape, Shape x, int order, std::vector<int> no_grad = {}) {
  OpCase c;
  c.name = std::string("graph_poly_basis/") + graph_polynomial_name(kind) + "_K" + std::to_string(order) + "_" +
           shape_str(lt_shape) + shape_str(x) + (no_grad.empty() ? "" : "_no_grad" + std::to_string(no_grad[0]));
  int64_t n = x[1], ch = x[2], batch = x[0];
  c.input_shapes = {lt_shape, x};
  c.no_grad = no_grad;
  c.build = [=](Graph&, const std::vector<Tensor>& in) { return graph_poly_basis(in[0], in[1], order, kind); };
  bool lt_batched = lt_shape.size() == 3;
  c.reference = [=](const std::vector<Values>& in) {
    auto p = ref::poly_basis(in[0], lt_batched, in[1], batch, n, ch, order, kind);
    Values stacked;
    for (int64_t r = 0; r < batch * n; ++r)
      for (const Values& pk : p) stacked.insert(stacked.end(), pk.begin() + r * ch, pk.begin() + (r + 1) * ch);
    return stacked;
  };
  c.adjust_input = [](int index, std::vector<float>& v) {
    if (index == 0)
      for (float& e : v) e *= 0.3f;
  };
  return c;
}

// The whole pixel-graph layer: L~ of the cosine adjacency of `features`, then the convolution of `signal` over it.
// With same_features the signal is the features (PoseLecTr), so x's gradient has both paths; otherwise the features'
// gradient comes through the adjacency alone.
OpCase pixel_graph_case(Kind kind, int64_t batch, int64_t n, int64_t c_in, int64_t c_feat, int order, int64_t c_out,
                        bool same_features) {
  OpCase c;
  c.name = std::string("pixel_graph_conv/") + graph_polynomial_name(kind) + "_K" + std::to_string(order) + "_B" +
           std::to_string(batch) + "_N" + std::to_string(n) + (same_features ? "" : "_separate_features");
  c.input_shapes = {{batch, n, c_in}, {order + 1, c_in, c_out}, {c_out}};
  if (!same_features) c.input_shapes.push_back({batch, n, c_feat});
  const double eps = 1e-6;
  c.build = [=](Graph&, const std::vector<Tensor>& in) {
    Tensor features = same_features ? in[0] : in[3];
    Tensor lt = rescaled_normalized_laplacian(cosine_adjacency(features, float(eps)));
    return graph_poly_conv(lt, in[0], in[1], in[2], kind);
  };
  c.reference = [=](const std::vector<Values>& in) {
    const Values& features = same_features ? in[0] : in[3];
    Values a = ref::cosine_adjacency(features, batch, n, same_features ? c_in : c_feat, eps);
    Values lt = ref::rescaled(ref::laplacian(a, batch, n), n, 2.0);
    auto p = ref::poly_basis(lt, true, in[0], batch, n, c_in, order, kind);
    return ref::poly_combine(p, in[1], in[2], batch * n, c_in, c_out);
  };
  return c;
}

VKPOSE_OP_CASES(graph) {
  // One node: its adjacency is 1 and its normalized Laplacian 0 whatever the features or the degree, so the
  // gradients are zero; forward only, and the Laplacian rescaled (to -1) so the output is not zero either.
  OpCase one_node = adjacency_case({1, 1, 4}, 1e-6f);
  one_node.check_grad = false;
  OpCase one_node_laplacian = laplacian_case("rescaled_normalized_laplacian", {1, 1}, 2.0f);
  one_node_laplacian.check_grad = false;
  std::vector<OpCase> cases = {
      adjacency_case({7, 5}, 1e-6f),
      adjacency_case({2, 7, 5}, 1e-6f),
      adjacency_case({1, 9, 3}, 0.05f),
      one_node,
      adjacency_case({2, 6, 5}, 1e-6f, true),
      laplacian_case("normalized_laplacian", {7, 7}, 2.0f),
      laplacian_case("normalized_laplacian", {2, 7, 7}, 2.0f),
      one_node_laplacian,
      laplacian_case("rescaled_normalized_laplacian", {2, 7, 7}, 2.0f),
      laplacian_case("rescaled_normalized_laplacian", {1, 9, 9}, 1.6f),
      laplacian_case("rescaled_laplacian", {2, 7, 7}, 2.0f),
      laplacian_case("rescaled_laplacian", {5, 5}, 1.5f),
      poly_conv_case(Kind::Legendre, {2, 7, 7}, {2, 7, 5}, 3, 3),
      poly_conv_case(Kind::Chebyshev, {2, 7, 7}, {2, 7, 5}, 3, 3),
      poly_conv_case(Kind::Legendre, {7, 7}, {2, 7, 5}, 2, 4),  // one L~ shared by the batch
      poly_conv_case(Kind::Legendre, {1, 7, 7}, {1, 7, 5}, 0, 3, false),
      poly_conv_case(Kind::Chebyshev, {1, 9, 9}, {1, 9, 4}, 1, 2),
      poly_conv_case(Kind::Legendre, {1, 9, 9}, {1, 9, 10}, 5, 9),
      basis_case(Kind::Legendre, {2, 7, 7}, {2, 7, 3}, 4),
      basis_case(Kind::Chebyshev, {1, 7, 7}, {1, 7, 3}, 3, {1}),
      basis_case(Kind::Legendre, {7, 7}, {2, 7, 3}, 2, {0}),
      pixel_graph_case(Kind::Legendre, 2, 7, 5, 5, 3, 3, true),
      pixel_graph_case(Kind::Chebyshev, 1, 9, 4, 4, 3, 2, true),
      pixel_graph_case(Kind::Legendre, 1, 7, 5, 4, 3, 3, false),
  };
  return cases;
}

// --- the recurrences against closed-form polynomials of the Laplacian's spectrum ---

// P_n(x) = 2^-n sum_k C(n, k)^2 (x - 1)^(n - k) (x + 1)^k: explicit coefficients, no recurrence, any x.
double legendre_closed_form(int n, double x) {
  double sum = 0, binom = 1;  // C(n, k)
  for (int k = 0; k <= n; ++k) {
    sum += binom * binom * std::pow(x - 1, n - k) * std::pow(x + 1, k);
    binom = binom * (n - k) / (k + 1);
  }
  return sum / std::pow(2.0, n);
}

// T_n(x) = cos(n arccos x) on [-1, 1].
double chebyshev_closed_form(int n, double x) { return std::cos(n * std::acos(std::clamp(x, -1.0, 1.0))); }

using Matrix = Eigen::MatrixXd;

struct SmallGraph {
  int64_t n = 7, c = 5;
  std::vector<float> features;
  Matrix lt;     // float64 L~ of the features' cosine adjacency
  Matrix basis;  // eigenvectors of L~
  Eigen::VectorXd spectrum;
};

// L~ of a feature-dependent adjacency in float64, and its eigen-decomposition L~ = U diag(mu) U^T.
SmallGraph small_graph(uint64_t seed, double lambda_max) {
  SmallGraph s;
  s.features = random_floats(size_t(s.n * s.c), seed);
  Values a = ref::cosine_adjacency(to_double(s.features), 1, s.n, s.c, 1e-6);
  Values lt = ref::rescaled(ref::laplacian(a, 1, s.n), s.n, lambda_max);
  s.lt = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(lt.data(), s.n, s.n);
  Eigen::SelfAdjointEigenSolver<Matrix> eig(s.lt);
  EXPECT_EQ(eig.info(), Eigen::Success);
  s.basis = eig.eigenvectors();
  s.spectrum = eig.eigenvalues();
  return s;
}

// The largest eigenvalue of L = I - D^-1/2 A D^-1/2 for the graph of `seed` (so that L~ spans [-1, 1] exactly).
double lambda_max_of(uint64_t seed) {
  SmallGraph s = small_graph(seed, 2.0);  // L~ = L - I at lambda_max = 2
  return s.spectrum.maxCoeff() + 1.0;
}

// Device basis P_k X (k = 0..order) over L~ computed on the device from the same features, against
// U diag(poly_k(mu)) U^T X from the eigen-decomposition.
void check_basis_against_spectrum(Kind kind, int order, double lambda_max, uint64_t seed) {
  SmallGraph s = small_graph(seed, lambda_max);
  // The normalized Laplacian's spectrum lies in [0, lambda_max] (lambda_max = 2 bounds it), so L~'s in [-1, 1].
  EXPECT_GE(s.spectrum.minCoeff(), -1.0 - 1e-9);
  EXPECT_LE(s.spectrum.maxCoeff(), 1.0 + 1e-9);
  const int64_t signal_c = 3;
  std::vector<float> signal = random_floats(size_t(s.n * signal_c), seed + 1);

  Graph g(device(), Graph::Mode::Eager);
  Tensor features = g.constant("features", {1, s.n, s.c}, s.features);
  Tensor x = g.constant("x", {1, s.n, signal_c}, signal);
  Tensor lt = rescaled_normalized_laplacian(cosine_adjacency(features, 1e-6f), float(lambda_max));
  Tensor basis = graph_poly_basis(lt, x, order, kind);
  ASSERT_EQ(basis.shape(), (Shape{1, s.n, (order + 1) * signal_c}));
  std::vector<float> got = g.read(basis);

  Matrix xm(s.n, signal_c);
  for (int64_t i = 0; i < s.n; ++i)
    for (int64_t k = 0; k < signal_c; ++k) xm(i, k) = signal[size_t(i * signal_c + k)];
  for (int k = 0; k <= order; ++k) {
    Eigen::VectorXd poly(s.n);
    for (int64_t e = 0; e < s.n; ++e) {
      double mu = s.spectrum(e);
      poly(e) = kind == Kind::Legendre ? legendre_closed_form(k, mu) : chebyshev_closed_form(k, mu);
      // The closed forms themselves against the standard library's Legendre polynomials / the Chebyshev identity.
      if (kind == Kind::Legendre) {
        EXPECT_NEAR(poly(e), std::legendre(unsigned(k), std::clamp(mu, -1.0, 1.0)), 1e-9);
      }
    }
    Matrix want = s.basis * poly.asDiagonal() * s.basis.transpose() * xm;
    double worst = 0;
    for (int64_t i = 0; i < s.n; ++i)
      for (int64_t c = 0; c < signal_c; ++c) {
        double v = got[size_t((i * (order + 1) + k) * signal_c + c)];  // block k of node i
        worst = std::max(worst, std::abs(v - want(i, c)) / (1 + std::abs(want(i, c))));
      }
    EXPECT_LE(worst, 2e-5) << graph_polynomial_name(kind) << " order " << k << " lambda_max " << lambda_max;
  }
}

TEST(graph, LegendreRecursionMatchesEigenDecomposition) {
  check_basis_against_spectrum(Kind::Legendre, 6, 2.0, 11);
  check_basis_against_spectrum(Kind::Legendre, 6, lambda_max_of(12), 12);  // spectrum reaching 1
}

TEST(graph, ChebyshevRecursionMatchesEigenDecomposition) {
  check_basis_against_spectrum(Kind::Chebyshev, 6, 2.0, 13);
  check_basis_against_spectrum(Kind::Chebyshev, 6, lambda_max_of(14), 14);
}

// The full convolution against sum_k U poly_k(mu) U^T X W_k + b on two graphs of one batch.
TEST(graph, PolyConvMatchesSpectralFilter) {
  const int order = 4;
  const int64_t c_out = 2;
  for (Kind kind : {Kind::Legendre, Kind::Chebyshev}) {
    SmallGraph g0 = small_graph(21, 2.0), g1 = small_graph(22, 2.0);
    int64_t n = g0.n, c = g0.c;
    std::vector<float> features = g0.features;
    features.insert(features.end(), g1.features.begin(), g1.features.end());
    std::vector<float> w = random_floats(size_t((order + 1) * c * c_out), 23), b = random_floats(size_t(c_out), 24);

    Graph g(device(), Graph::Mode::Eager);
    Tensor x = g.constant("x", {2, n, c}, features);
    Tensor lt = GraphPolyConv::feature_laplacian(x);
    Tensor y = graph_poly_conv(lt, x, g.constant("w", {order + 1, c, c_out}, w), g.constant("b", {c_out}, b), kind);
    std::vector<float> got = g.read(y);
    for (int64_t bi = 0; bi < 2; ++bi) {
      const SmallGraph& s = bi == 0 ? g0 : g1;
      Matrix xm(n, c), want = Matrix::Zero(n, c_out);
      for (int64_t i = 0; i < n; ++i)
        for (int64_t k = 0; k < c; ++k) xm(i, k) = features[size_t((bi * n + i) * c + k)];
      for (int k = 0; k <= order; ++k) {
        Eigen::VectorXd poly(n);
        for (int64_t e = 0; e < n; ++e)
          poly(e) =
              kind == Kind::Legendre ? legendre_closed_form(k, s.spectrum(e)) : chebyshev_closed_form(k, s.spectrum(e));
        Matrix wk(c, c_out);
        for (int64_t ci = 0; ci < c; ++ci)
          for (int64_t o = 0; o < c_out; ++o) wk(ci, o) = w[size_t((k * c + ci) * c_out + o)];
        want += s.basis * poly.asDiagonal() * s.basis.transpose() * xm * wk;
      }
      for (int64_t i = 0; i < n; ++i)
        for (int64_t o = 0; o < c_out; ++o) {
          double expect = want(i, o) + b[size_t(o)];
          EXPECT_NEAR(got[size_t((bi * n + i) * c_out + o)], expect, 2e-5 * (1 + std::abs(expect)))
              << graph_polynomial_name(kind) << " batch " << bi << " node " << i << " channel " << o;
        }
    }
  }
}

// The normalized Laplacian of a cosine adjacency is symmetric with a spectrum in [0, 2) (self loops keep it away
// from the bipartite bound); D^1/2 1 is its null vector.
TEST(graph, NormalizedLaplacianSpectrum) {
  const int64_t n = 9, c = 4;
  std::vector<float> xv = random_floats(size_t(n * c), 31);
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = cosine_adjacency(g.constant("x", {n, c}, xv));
  std::vector<float> av = g.read(a), lv = g.read(normalized_laplacian(a));
  Matrix l(n, n);
  Eigen::VectorXd sqrt_d = Eigen::VectorXd::Zero(n);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < n; ++j) {
      l(i, j) = lv[size_t(i * n + j)];
      sqrt_d(i) += av[size_t(i * n + j)];
    }
  sqrt_d = sqrt_d.cwiseSqrt();
  EXPECT_LE((l - l.transpose()).cwiseAbs().maxCoeff(), 1e-6);
  Eigen::SelfAdjointEigenSolver<Matrix> eig(0.5 * (l + l.transpose()));
  EXPECT_NEAR(eig.eigenvalues().minCoeff(), 0.0, 1e-5);
  EXPECT_LT(eig.eigenvalues().maxCoeff(), 2.0);
  EXPECT_LE((l * sqrt_d).cwiseAbs().maxCoeff(), 1e-5);
}

// A trained graph layer as a compiled step (planned memory, recorded once, replayed twice): the parameter
// gradients and the features' gradient equal the eager graph's.
TEST(graph, CompiledStepMatchesEager) {
  const int64_t batch = 2, n = 13, c = 6;
  Shape xs = {batch, n, c};
  std::vector<float> xv = random_floats(size_t(numel(xs)), 41);
  auto build = [&](Graph& g, Tensor x) {
    GraphPolyConv conv(g, "gconv", c, 4, 3, Kind::Legendre);
    Tensor y = conv(GraphPolyConv::feature_laplacian(x), x);
    g.backward(sum(mul(y, y)));
    return std::vector<Tensor>{conv.weight, conv.bias, x};
  };
  Graph eager(device(), Graph::Mode::Eager);
  auto pe = build(eager, eager.constant("x", xs, xv, true));
  Graph captured(device(), Graph::Mode::Capture);
  Tensor x = captured.input("x", xs);
  captured.info(x).requires_grad = true;
  auto pc = build(captured, x);
  for (Tensor p : pc) captured.retain(captured.grad(p));
  CompiledStep step = captured.compile();
  step.upload(x, xv);
  for (int run = 0; run < 2; ++run) {
    step.run();
    for (size_t k = 0; k < pc.size(); ++k) {
      std::vector<float> want = eager.read(eager.grad(pe[k])), got = step.read(captured.grad(pc[k]));
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i)
        EXPECT_NEAR(got[i], want[i], 1e-4 * (1 + std::abs(want[i]))) << "run " << run << " tensor " << k << " at " << i;
    }
  }
}

TEST(graph, ArgumentErrorsNameTheTensors) {
  Graph g(device(), Graph::Mode::Eager);
  auto zeros = [&](const std::string& name, const Shape& s) {
    return g.constant(name, s, std::vector<float>(size_t(numel(s)), 0.0f));
  };
  expect_error([&] { cosine_adjacency(zeros("flat", {5})); }, {"cosine_adjacency", "'flat'", "[..., N, C]"});
  expect_error(
      [&] {
        normalized_laplacian(zeros("rect", {2, 3, 4}));
      },
      {"normalized_laplacian", "'rect'", "[2, 3, 4]"});
  expect_error([&] { rescaled_laplacian(zeros("l", {3, 3}), 0.0f); }, {"rescaled_laplacian", "lambda_max"});
  Tensor lt = zeros("lt", {2, 7, 7});
  expect_error(
      [&] {
        graph_poly_conv(lt, zeros("x", {2, 6, 5}), zeros("w", {4, 5, 3}), Tensor(), Kind::Legendre);
      },
      {"graph_poly_basis", "'x'", "N = 7"});
  expect_error(
      [&] {
        graph_poly_conv(lt, zeros("x", {2, 7, 4}), zeros("w", {4, 5, 3}), Tensor(), Kind::Legendre);
      },
      {"graph_poly_conv", "'x'", "4 channels", "'w'", "expects 5"});
  expect_error(
      [&] {
        graph_poly_conv(lt, zeros("x", {3, 7, 5}), zeros("w", {4, 5, 3}), Tensor(), Kind::Chebyshev);
      },
      {"graph_poly_basis", "batch dimensions"});
  expect_error(
      [&] {
        graph_poly_conv(lt, zeros("x", {2, 7, 5}), zeros("w", {4, 5, 3}), zeros("b", {2}), Kind::Legendre);
      },
      {"graph_poly_conv", "bias 'b'", "[3]"});
  expect_error(
      [&] {
        graph_poly_conv(lt, zeros("x", {2, 7, 5}), zeros("w", {5, 3}), Tensor(), Kind::Legendre);
      },
      {"graph_poly_conv", "weight 'w'", "[K + 1, C_in, C_out]"});
}

}  // namespace
}  // namespace vkp::test
