#pragma once
// Latent Semantic Analysis as the camera-pose CNN paper uses it (section 2): a truncated SVD of the training feature
// matrix without centering (as scikit-learn's TruncatedSVD), z = scale * x V_k, scaled by one scalar so that the
// projected training features have unit RMS. Kept apart from the model so that its Eigen decompositions compile in one
// small file.
#include <cstdint>
#include <vector>

namespace vkp {

enum class LsaSolver { Auto, Exact, Randomized };

struct LsaConfig {
  int64_t components = 1000;  // the camera-pose CNN paper: "a 1000-dimensional feature vector"
  // Exact: the eigen-decomposition of the smaller Gram matrix (X^T X or X X^T), whose eigenvalues are the squared
  // singular values. Randomized: Halko, Martinsson & Tropp (2011), a Gaussian range finder with power iterations
  // (re-orthonormalized by Householder QR), then the eigen-decomposition of the small sketch's Gram matrix B B^T.
  // Auto: Exact unless the rank kept is under half of min(rows, dim).
  LsaSolver solver = LsaSolver::Auto;
  int oversampling = 10;
  int power_iterations = 4;
  uint64_t seed = 0;
};

// z = scale * x V_k for x of input_dim values; the components (rows of V_k^T) are orthonormal.
struct LsaProjection {
  int64_t input_dim = 0;
  int64_t components = 0;               // min(requested, rows, dim) of the fit
  std::vector<float> basis;             // [components, input_dim] row-major
  std::vector<double> singular_values;  // descending, of the (unscaled) training matrix
  float scale = 1.0f;

  // [rows, input_dim] -> [rows, components].
  std::vector<float> transform(const std::vector<float>& x, int64_t rows) const;
};

// `features` is [rows, dim] row-major. Each component's sign is fixed so its largest-magnitude entry is positive.
LsaProjection fit_lsa(const std::vector<float>& features, int64_t rows, int64_t dim, const LsaConfig& config = {});

}  // namespace vkp
