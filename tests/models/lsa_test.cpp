// The camera-pose CNN's LSA (models/lsa.h) against float64 references: Eigen's JacobiSVD of a small matrix (the library
// itself uses no SVD, to keep its compile time small) for the randomized fit, and a factorization built by hand for
// the exact one; reconstruction error against the Eckart-Young optimum.
#include "models/lsa.h"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>

#include "runtime/random.h"
#include "test_support.h"

namespace vkp {
namespace {

using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// rows x dim with singular values decaying geometrically (and a little isotropic noise).
std::vector<float> decaying_matrix(int64_t rows, int64_t dim, uint64_t seed) {
  Rng rng(seed, "lsa.matrix");
  std::vector<float> x(size_t(rows * dim));
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < dim; ++c) x[size_t(r * dim + c)] = float(rng.normal() * std::pow(0.8, double(c)));
  return x;
}

Eigen::MatrixXd as_double(const std::vector<float>& v, int64_t rows, int64_t cols) {
  return Eigen::Map<const RowMatrixF>(v.data(), rows, cols).cast<double>();
}

TEST(Lsa, RandomizedFitMatchesJacobiSvdReference) {
  const int64_t rows = 60, dim = 40, k = 10;
  std::vector<float> x = decaying_matrix(rows, dim, 3);
  Eigen::MatrixXd X = as_double(x, rows, dim);
  // Mixing the columns by a random rotation keeps the spectrum but hides the axes.
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(as_double(test::random_floats(size_t(dim * dim), 4), dim, dim));
  Eigen::MatrixXd mix = qr.householderQ();
  X = X * mix;
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < dim; ++c) x[size_t(r * dim + c)] = float(X(r, c));
  X = as_double(x, rows, dim);

  Eigen::JacobiSVD<Eigen::MatrixXd> ref(X, Eigen::ComputeThinV);
  LsaProjection lsa = fit_lsa(x, rows, dim, {.components = k, .solver = LsaSolver::Randomized, .seed = 7});
  ASSERT_EQ(lsa.components, k);
  ASSERT_EQ(lsa.basis.size(), size_t(k * dim));
  for (int64_t i = 0; i < k; ++i)
    EXPECT_NEAR(lsa.singular_values[size_t(i)], ref.singularValues()[i], 1e-4 * ref.singularValues()[0]) << i;

  Eigen::MatrixXd B = as_double(lsa.basis, k, dim);  // rows are the components
  EXPECT_LT((B * B.transpose() - Eigen::MatrixXd::Identity(k, k)).cwiseAbs().maxCoeff(), 1e-5);
  // Eckart-Young: the best rank-k reconstruction error is the norm of the dropped singular values.
  const double optimal = ref.singularValues().tail(dim - k).norm();
  const double achieved = (X - X * B.transpose() * B).norm();
  EXPECT_LT(achieved, optimal * (1 + 1e-4) + 1e-5);
  EXPECT_GE(achieved, optimal * (1 - 1e-5));
}

TEST(Lsa, ExactFitRecoversAHandBuiltFactorization) {
  const int64_t rows = 12, dim = 8, k = 3;
  Eigen::HouseholderQR<Eigen::MatrixXd> qu(as_double(test::random_floats(size_t(rows * rows), 11), rows, rows));
  Eigen::HouseholderQR<Eigen::MatrixXd> qv(as_double(test::random_floats(size_t(dim * dim), 12), dim, dim));
  Eigen::MatrixXd U = Eigen::MatrixXd(qu.householderQ()).leftCols(dim), V = qv.householderQ();
  const std::vector<double> s = {9, 7, 5, 3, 2, 1, 0.5, 0.25};
  Eigen::MatrixXd X = U * Eigen::Map<const Eigen::VectorXd>(s.data(), dim).asDiagonal() * V.transpose();
  std::vector<float> x(size_t(rows * dim));
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < dim; ++c) x[size_t(r * dim + c)] = float(X(r, c));

  LsaProjection lsa = fit_lsa(x, rows, dim, {.components = k, .solver = LsaSolver::Exact});
  ASSERT_EQ(lsa.components, k);
  for (int64_t i = 0; i < k; ++i) {
    EXPECT_NEAR(lsa.singular_values[size_t(i)], s[size_t(i)], 1e-5) << i;
    double dot = 0;
    for (int64_t c = 0; c < dim; ++c) dot += double(lsa.basis[size_t(i * dim + c)]) * V(c, i);
    EXPECT_NEAR(std::abs(dot), 1.0, 1e-5) << "component " << i << " is not +-V[:, " << i << "]";
  }
  // scale makes the projected training features unit RMS: sum(s_i^2, i < k) * scale^2 = rows * k.
  EXPECT_NEAR(double(lsa.scale), std::sqrt(double(rows * k) / (81.0 + 49.0 + 25.0)), 1e-5);
  std::vector<float> z = lsa.transform(x, rows);
  double sq = 0;
  for (float v : z) sq += double(v) * v;
  EXPECT_NEAR(sq / double(rows * k), 1.0, 1e-4);
  // More components than the rank allows: clipped to min(rows, dim).
  EXPECT_EQ(fit_lsa(x, rows, dim, {.components = 100}).components, dim);
  test::expect_error([&] { fit_lsa(x, rows, dim + 1); }, {"lsa", "rows"});
}

// Fewer images than feature dimensions (the camera-pose CNN paper: a few hundred images of 4096 fc7 values): the exact
// solver takes the X X^T side; singular values and the rank-k reconstruction error match JacobiSVD.
TEST(Lsa, ExactFitOfAWideMatrixMatchesJacobiSvd) {
  const int64_t rows = 15, dim = 53, k = 6;
  std::vector<float> x = decaying_matrix(rows, dim, 21);
  Eigen::MatrixXd X = as_double(x, rows, dim);
  Eigen::JacobiSVD<Eigen::MatrixXd> ref(X, Eigen::ComputeThinV);
  LsaProjection lsa = fit_lsa(x, rows, dim, {.components = k, .solver = LsaSolver::Exact});
  ASSERT_EQ(lsa.components, k);
  for (int64_t i = 0; i < k; ++i)
    EXPECT_NEAR(lsa.singular_values[size_t(i)], ref.singularValues()[i], 1e-6 * ref.singularValues()[0]) << i;
  Eigen::MatrixXd B = as_double(lsa.basis, k, dim);
  EXPECT_LT((B * B.transpose() - Eigen::MatrixXd::Identity(k, k)).cwiseAbs().maxCoeff(), 1e-5);
  const double optimal = ref.singularValues().tail(rows - k).norm();
  EXPECT_NEAR((X - X * B.transpose() * B).norm(), optimal, 1e-4 * optimal + 1e-6);
  // Each component's largest-magnitude entry is positive.
  for (int64_t i = 0; i < k; ++i) {
    Eigen::Index largest = 0;
    B.row(i).cwiseAbs().maxCoeff(&largest);
    EXPECT_GT(B(i, largest), 0.0) << "component " << i;
  }
}

}  // namespace
}  // namespace vkp
