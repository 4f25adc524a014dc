#pragma once
// Graph ops on a dense pixel graph (PoseLecTr eqs. 2-8; ChebNet for the Chebyshev ablation): the
// cosine-similarity adjacency of node features, the normalized and rescaled Laplacians, and polynomial graph
// convolution. Node tensors are [..., N, C] (leading axes are batch), graph matrices [..., N, N]. Gradients flow
// through every step, so a feature-dependent adjacency is trained through.
#include "runtime/tensor.h"

namespace vkp {

// A_ij = max(xh_i . xh_j, 0) + eps with xh_i = x_i / max(|x_i|, 1e-12) (rows of x [..., N, C]): cosine similarity,
// negatives clamped to 0, then eps added to every entry (the diagonal included), so every degree is at least
// N eps > 0 even for an all-zero feature row. A is symmetric, with A_ii = 1 + eps for nonzero rows.
Tensor cosine_adjacency(Tensor x, float eps = 1e-6f);

// L = I - D^-1/2 A D^-1/2 with d_i = sum_j A_ij (row sums; A need not be symmetric). A node of degree <= 0 gets
// d_i^-1/2 = 0 (its row and column of L are those of I).
Tensor normalized_laplacian(Tensor a);

// L~ = 2 L / lambda_max - I, which maps the spectrum [0, lambda_max] onto [-1, 1] (lambda_max = 2 bounds the
// normalized Laplacian's spectrum).
Tensor rescaled_laplacian(Tensor l, float lambda_max = 2.0f);

// rescaled_laplacian(normalized_laplacian(a), lambda_max) in one pass over A (and one backward pass fewer):
// L~ = (2 / lambda_max - 1) I - (2 / lambda_max) D^-1/2 A D^-1/2.
Tensor rescaled_normalized_laplacian(Tensor a, float lambda_max = 2.0f);

enum class GraphPolynomial { Legendre, Chebyshev };
const char* graph_polynomial_name(GraphPolynomial kind);

// The basis signals P_0 X .. P_K X of x [..., N, C] over the rescaled Laplacian lt ([..., N, N], or [N, N] shared by
// the batch), stacked along channels: [..., N, (K + 1) C] with P_k X in channels [k C, (k + 1) C). P_0 X = X,
// P_1 X = L~ X, then
//   Legendre (the PoseLecTr paper's eq. 7):  P_{k+1} X = ((2k + 1) L~ P_k X - k P_{k-1} X) / (k + 1)
//   Chebyshev:                   T_{k+1} X = 2 L~ T_k X - T_{k-1} X
// One backward rule runs the recurrence in reverse (dP_k = G_k + alpha_k L~^T dP_{k+1} + beta_{k+1} dP_{k+2}) and
// forms dL~ = sum_k alpha_k dP_{k+1} P_k^T as a single GEMM, instead of K products and K - 1 accumulations.
Tensor graph_poly_basis(Tensor lt, Tensor x, int order, GraphPolynomial kind);

// y = sum_k P_k(L~) X W_k + bias (the PoseLecTr paper's eq. 8 with a weight matrix per order): x [..., N, C_in], weight
// [K + 1, C_in, C_out] (K = order), bias [C_out] or an invalid Tensor(); y [..., N, C_out].
Tensor graph_poly_conv(Tensor lt, Tensor x, Tensor weight, Tensor bias, GraphPolynomial kind);

}  // namespace vkp
