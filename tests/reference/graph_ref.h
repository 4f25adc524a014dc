#pragma once
// Float64 CPU references of the graph ops (cosine adjacency, Laplacians, polynomial graph convolution) and of
// bilinear pooling, written from the formulas in layers/ops/graph.h and bilinear_pool.h with plain loops.
#include <algorithm>
#include <cmath>
#include <vector>

#include "layers/ops/graph.h"

namespace vkp::ref {

using Values = std::vector<double>;

// x [batch, n, c] -> A [batch, n, n], A_ij = max(xh_i . xh_j, 0) + eps, xh_i = x_i / max(|x_i|, 1e-12).
inline Values cosine_adjacency(const Values& x, int64_t batch, int64_t n, int64_t c, double eps) {
  Values xh(x.size());
  for (int64_t r = 0; r < batch * n; ++r) {
    double sq = 0;
    for (int64_t k = 0; k < c; ++k) sq += x[size_t(r * c + k)] * x[size_t(r * c + k)];
    double norm = std::max(std::sqrt(sq), 1e-12);
    for (int64_t k = 0; k < c; ++k) xh[size_t(r * c + k)] = x[size_t(r * c + k)] / norm;
  }
  Values a(size_t(batch * n * n));
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j < n; ++j) {
        double dot = 0;
        for (int64_t k = 0; k < c; ++k) dot += xh[size_t((b * n + i) * c + k)] * xh[size_t((b * n + j) * c + k)];
        a[size_t((b * n + i) * n + j)] = std::max(dot, 0.0) + eps;
      }
  return a;
}

// c0 I - c1 D^-1/2 A D^-1/2 per matrix of a [batch, n, n], d_i = sum_j A_ij (d_i^-1/2 = 0 where d_i <= 0).
inline Values laplacian(const Values& a, int64_t batch, int64_t n, double c0 = 1.0, double c1 = 1.0) {
  Values out(a.size());
  for (int64_t b = 0; b < batch; ++b) {
    std::vector<double> r(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      double d = 0;
      for (int64_t j = 0; j < n; ++j) d += a[size_t((b * n + i) * n + j)];
      r[size_t(i)] = d > 0 ? 1.0 / std::sqrt(d) : 0.0;
    }
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j < n; ++j) {
        size_t at = size_t((b * n + i) * n + j);
        out[at] = (i == j ? c0 : 0.0) - c1 * r[size_t(i)] * a[at] * r[size_t(j)];
      }
  }
  return out;
}

// 2 L / lambda_max - I per matrix.
inline Values rescaled(const Values& l, int64_t n, double lambda_max) {
  Values out(l.size());
  for (size_t at = 0; at < l.size(); ++at) {
    int64_t i = int64_t(at) / n % n, j = int64_t(at) % n;
    out[at] = 2.0 * l[at] / lambda_max - (i == j ? 1.0 : 0.0);
  }
  return out;
}

// The basis P_0 X .. P_K X by the three-term recurrences; lt [batch, n, n] or one shared [n, n] (lt_batched false),
// x [batch, n, c].
inline std::vector<Values> poly_basis(const Values& lt, bool lt_batched, const Values& x, int64_t batch, int64_t n,
                                      int64_t c, int order, GraphPolynomial kind) {
  auto apply = [&](const Values& p) {
    Values y(p.size(), 0.0);
    for (int64_t b = 0; b < batch; ++b)
      for (int64_t i = 0; i < n; ++i)
        for (int64_t j = 0; j < n; ++j) {
          double l = lt[size_t(((lt_batched ? b : 0) * n + i) * n + j)];
          for (int64_t k = 0; k < c; ++k) y[size_t((b * n + i) * c + k)] += l * p[size_t((b * n + j) * c + k)];
        }
    return y;
  };
  std::vector<Values> p = {x};
  if (order >= 1) p.push_back(apply(x));
  for (int k = 1; k < order; ++k) {
    Values lp = apply(p[size_t(k)]), next(x.size());
    for (size_t e = 0; e < next.size(); ++e)
      next[e] = kind == GraphPolynomial::Legendre ? ((2 * k + 1) * lp[e] - k * p[size_t(k) - 1][e]) / (k + 1)
                                                  : 2 * lp[e] - p[size_t(k) - 1][e];
    p.push_back(next);
  }
  return p;
}

// sum_k P_k X W_k + bias over the basis signals p (each [batch, n, c_in]); w [K + 1, c_in, c_out], bias [c_out] or
// empty.
inline Values poly_combine(const std::vector<Values>& p, const Values& w, const Values& bias, int64_t rows,
                           int64_t c_in, int64_t c_out) {
  Values y(size_t(rows * c_out), 0.0);
  for (size_t k = 0; k < p.size(); ++k)
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t o = 0; o < c_out; ++o) {
        double acc = 0;
        for (int64_t ci = 0; ci < c_in; ++ci)
          acc += p[k][size_t(r * c_in + ci)] * w[size_t((int64_t(k) * c_in + ci) * c_out + o)];
        y[size_t(r * c_out + o)] += acc;
      }
  if (!bias.empty())
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t o = 0; o < c_out; ++o) y[size_t(r * c_out + o)] += bias[size_t(o)];
  return y;
}

// a [batch, c, hw], b [batch, d, hw] -> [batch, c d]: the mean outer product, then sign(z) sqrt(|z| + eps) and
// z / max(|z|, 1e-12) per sample as the flags ask.
inline Values bilinear_pool(const Values& a, const Values& b, int64_t batch, int64_t c, int64_t d, int64_t hw,
                            bool signed_sqrt, bool l2, double eps) {
  Values y(size_t(batch * c * d));
  for (int64_t s = 0; s < batch; ++s) {
    double sq = 0;
    for (int64_t i = 0; i < c; ++i)
      for (int64_t j = 0; j < d; ++j) {
        double z = 0;
        for (int64_t l = 0; l < hw; ++l) z += a[size_t((s * c + i) * hw + l)] * b[size_t((s * d + j) * hw + l)];
        z /= double(hw);
        if (signed_sqrt) z = (z > 0 ? 1.0 : z < 0 ? -1.0 : 0.0) * std::sqrt(std::abs(z) + eps);
        y[size_t((s * c + i) * d + j)] = z;
        sq += z * z;
      }
    if (l2)
      for (int64_t e = 0; e < c * d; ++e) y[size_t(s * c * d + e)] /= std::max(std::sqrt(sq), 1e-12);
  }
  return y;
}

}  // namespace vkp::ref
