#pragma once
// Polynomial graph convolution over a rescaled Laplacian (the PoseLecTr paper's sec. 3.2: Legendre; Chebyshev for the
// PoseLecTr+ ablation): y = sum_{k=0..K} P_k(L~) X W_k + b.
#include <string>

#include "layers/ops/graph.h"
#include "runtime/graph.h"

namespace vkp {

class GraphPolyConv {
 public:
  // Parameters "<name>.weight" [K + 1, C_in, C_out] and "<name>.bias" [C_out], U(-1/sqrt((K + 1) C_in), ...) as a
  // linear layer over the K + 1 stacked basis signals.
  GraphPolyConv(Graph& g, const std::string& name, int64_t in_channels, int64_t out_channels, int order,
                GraphPolynomial kind = GraphPolynomial::Legendre, bool bias = true);
  // x [..., N, C_in] over lt [..., N, N] (or [N, N]), the rescaled Laplacian -> [..., N, C_out].
  Tensor operator()(Tensor lt, Tensor x) const;

  // The pixel graph of the PoseLecTr paper: L~ of the cosine-similarity adjacency of the node features [..., N, C].
  static Tensor feature_laplacian(Tensor features, float eps = 1e-6f, float lambda_max = 2.0f);

  Tensor weight, bias;
  int order;
  GraphPolynomial kind;
};

}  // namespace vkp
