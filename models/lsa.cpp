#include "models/lsa.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>

#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp {

namespace {

using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

Eigen::MatrixXd orthonormal_columns(const Eigen::MatrixXd& m) {
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(m);
  return qr.householderQ() * Eigen::MatrixXd::Identity(m.rows(), m.cols());
}

// The k leading right singular vectors V [dim, k] and singular values of M [r, dim] from the eigen-decomposition of
// its Gram matrix: M M^T = U S^2 U^T when r <= dim (then V = M^T U / s), else M^T M = V S^2 V^T.
void leading_singular_pairs(const Eigen::MatrixXd& M, int64_t k, Eigen::MatrixXd& V, Eigen::VectorXd& s) {
  const bool wide = M.rows() <= M.cols();
  const Eigen::MatrixXd gram = wide ? Eigen::MatrixXd(M * M.transpose()) : Eigen::MatrixXd(M.transpose() * M);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(gram);
  if (eig.info() != Eigen::Success) fail("lsa: the eigen-decomposition of the {}x{} Gram matrix failed", gram.rows(),
                                         gram.cols());
  const Eigen::Index n = gram.rows();  // eigenvalues ascending: the leading ones are at the end
  s.resize(k);
  V.resize(M.cols(), k);
  for (int64_t j = 0; j < k; ++j) {
    const Eigen::Index e = n - 1 - j;
    s(j) = std::sqrt(std::max(eig.eigenvalues()(e), 0.0));
    if (!wide) {
      V.col(j) = eig.eigenvectors().col(e);
    } else if (s(j) > 0) {
      V.col(j) = M.transpose() * eig.eigenvectors().col(e) / s(j);
    } else {
      V.col(j).setZero();  // beyond the rank: no direction carries energy
    }
  }
}

}  // namespace

std::vector<float> LsaProjection::transform(const std::vector<float>& x, int64_t rows) const {
  if (int64_t(x.size()) != rows * input_dim)
    fail("lsa: transform of {} values is not {} rows of {} features", x.size(), rows, input_dim);
  Eigen::Map<const RowMatrixF> X(x.data(), rows, input_dim);
  Eigen::Map<const RowMatrixF> B(basis.data(), components, input_dim);
  std::vector<float> z(size_t(rows * components));
  Eigen::Map<RowMatrixF> Z(z.data(), rows, components);
  Z.noalias() = (X * B.transpose()) * scale;
  return z;
}

LsaProjection fit_lsa(const std::vector<float>& features, int64_t rows, int64_t dim, const LsaConfig& c) {
  if (rows <= 0 || dim <= 0 || int64_t(features.size()) != rows * dim)
    fail("lsa: {} feature values are not {} rows of {} dimensions", features.size(), rows, dim);
  if (c.components <= 0) fail("lsa: components {} must be positive", c.components);
  const int64_t full_rank = std::min(rows, dim);
  const int64_t k = std::min(c.components, full_rank);
  const Eigen::MatrixXd X = Eigen::Map<const RowMatrixF>(features.data(), rows, dim).cast<double>();
  bool exact = c.solver == LsaSolver::Exact || (c.solver == LsaSolver::Auto && 2 * k >= full_rank);
  const int64_t sketch = std::min(full_rank, k + std::max(0, c.oversampling));
  if (sketch >= full_rank) exact = true;  // a sketch as wide as the matrix's rank saves nothing

  Eigen::MatrixXd V;  // [dim, k]
  Eigen::VectorXd s;
  if (exact) {
    leading_singular_pairs(X, k, V, s);
  } else {
    Rng rng(c.seed, "lsa.sketch");
    Eigen::MatrixXd omega(dim, sketch);
    for (int64_t j = 0; j < sketch; ++j)
      for (int64_t i = 0; i < dim; ++i) omega(i, j) = rng.normal();
    Eigen::MatrixXd Q = orthonormal_columns(X * omega);  // [rows, sketch], spans X's dominant range
    for (int it = 0; it < c.power_iterations; ++it) {
      const Eigen::MatrixXd W = orthonormal_columns(X.transpose() * Q);
      Q = orthonormal_columns(X * W);
    }
    leading_singular_pairs(Q.transpose() * X, k, V, s);  // B = Q^T X, [sketch, dim]
  }

  LsaProjection lsa;
  lsa.input_dim = dim;
  lsa.components = k;
  lsa.basis.resize(size_t(k * dim));
  lsa.singular_values.assign(s.data(), s.data() + k);
  for (int64_t j = 0; j < k; ++j) {
    Eigen::Index largest = 0;
    V.col(j).cwiseAbs().maxCoeff(&largest);
    const double sign = V(largest, j) < 0 ? -1.0 : 1.0;
    for (int64_t i = 0; i < dim; ++i) lsa.basis[size_t(j * dim + i)] = float(sign * V(i, j));
  }
  // The projected training matrix X V has squared Frobenius norm sum(s^2): unit RMS after scaling.
  const double energy = s.squaredNorm() / double(rows * k);
  lsa.scale = energy > 0 ? float(1.0 / std::sqrt(energy)) : 1.0f;
  return lsa;
}

}  // namespace vkp
