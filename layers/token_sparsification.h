#pragma once
// STPose's encoder token sparsification (TAS, the STPose paper's section 3.5.1, eq. 3) and encoder cross-layer
// connection (ECN, section 3.5.2).
//
// TAS: a scoring network s rates every token of x [N, S, C]; per batch item the K = max(1, floor(keep_ratio S))
// best tokens X_k go through the encoder layer (a caller-given function: deformable attention + FFN with their
// residuals and LayerNorms in STPose) and the others pass through unchanged (eq. 3).
//   Selection order: score descending, ties to the lower token index, NaN scores last (ranked as -inf); the
//   kept tokens are handed to the layer in that order (best first).
//   The paper gives no value of k; the default keep_ratio 0.1 is Sparse DETR's headline keep ratio (rho = 10%),
//   the token-sparsification scheme STPose's scoring network follows. The scoring network is not specified
//   either: here Linear(C, hidden) - ReLU - Linear(hidden, 1) (hidden = C by default), one logit per token.
//
// Gradients. Top-k selection is piecewise constant in the scores, so eq. 3 alone gives the scoring network no
// gradient. ScoreGradient picks the relaxation (r a kept token, u_r the layer's output for it, g = sigmoid):
//   StraightThrough (default): the forward is eq. 3 exactly (y_r = u_r, bit-exact), and the backward is that of
//     y_r = x_r + m_r (u_r - x_r) with m_r = 1 + g(s_r) - stopgrad(g(s_r)), whose value is 1: dy/du = 1,
//     no direct dy/dx on kept rows, dL/ds_r = g'(s_r) <dL/dy_r, u_r - x_r>. The forward is the paper's;
//     the score gradient says "raise the score of a token whose update helps the loss".
//   SigmoidGate: the forward itself is y_r = x_r + g(s_r) (u_r - x_r) (DynamicViT-style soft gate of the
//     update; eq. 3 is its limit g -> 1) and the backward is its exact gradient. Its score gradient is the same
//     as StraightThrough's for the same dL/dy, which the tests use to check the latter by finite differences.
//   None: no gradient to the scores (Sparse DETR trains its scorer with a separate loss).
// In every mode unkept rows are copied bit-exactly and pass their gradient through unchanged, and the kept
// tokens' gradient reaches x through the gather (and through the scoring network).
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "layers/linear.h"
#include "runtime/graph.h"

namespace vkp {

enum class ScoreGradient { StraightThrough, SigmoidGate, None };

// The kept tokens of every batch item: index [N K] i32 holds rows of the [N S] view (n S + s), best first;
// inverse [N S] i32 holds, for each row, its position in index or -1.
struct TokenSelection {
  Tensor index, inverse;
  int64_t n = 0, s = 0, k = 0;
};

// Top-k of scores [N, S] per row (the order above). No gradient.
TokenSelection select_top_tokens(Tensor scores, int64_t k);
// x [N, S, ...] -> [N, K, ...]: the kept rows, in selection order (index_select; gradient scattered back).
Tensor gather_tokens(Tensor x, const TokenSelection& sel);
// x [N, S, C] with the kept rows replaced by updated [N, K, C] as ScoreGradient says; scores [N, S] (the
// logits the selection came from; unused by None).
Tensor merge_tokens(Tensor x, Tensor updated, Tensor scores, const TokenSelection& sel, ScoreGradient mode);

struct TokenSparsificationConfig {
  int64_t d_model = 256;
  int64_t hidden = 0;  // scoring network width; 0 = d_model
  double keep_ratio = 0.1;
  ScoreGradient score_gradient = ScoreGradient::StraightThrough;
};

// What the encoder layer sees: the kept tokens [N, K, C], the per-token side inputs (reference points,
// position embeddings: each [N, S, ...]) gathered the same way [N, K, ...], the selection, and the full token
// sequence [N, S, C] (the value map of deformable attention).
struct SelectedTokens {
  Tensor tokens;
  std::vector<Tensor> side;
  TokenSelection selection;
  Tensor full;
};
// Returns the updated kept tokens [N, K, C].
using SparseLayerFn = std::function<Tensor(const SelectedTokens&)>;

class TokenSparsification {
 public:
  // Declares <name>.score.0.{weight,bias} [hidden, C] and <name>.score.2.{weight,bias} [1, hidden].
  TokenSparsification(Graph& g, const std::string& name, TokenSparsificationConfig config = {});

  Tensor scores(Tensor x) const;  // [N, S, C] -> [N, S] logits
  int64_t kept(int64_t s) const;  // max(1, floor(keep_ratio s)), at most s
  // x [N, S, C]; side: tensors [N, S, ...] gathered for the layer. Returns [N, S, C].
  Tensor operator()(Tensor x, const std::vector<Tensor>& side, const SparseLayerFn& layer) const;

  TokenSparsificationConfig config;
  Linear score_hidden, score_out;
};

// ECN. The paper: "The fusion information of encoders a_i and a_{i+2} is the input information of encoder
// a_{i+3}" with no formula for the fusion; Sum (a_i + a_{i+2}, parameter-free, the residual-style reading) is the
// default, ConcatLinear (Linear(2C -> C) over [a_i, a_{i+2}]) the learned alternative.
enum class CrossLayerFusion { Sum, ConcatLinear };

class EncoderCrossLayer {
 public:
  // ConcatLinear declares <name>.weight [C, 2C] and <name>.bias [C].
  EncoderCrossLayer(Graph& g, const std::string& name, int64_t d_model, CrossLayerFusion fusion = CrossLayerFusion::Sum);
  Tensor operator()(Tensor a_i, Tensor a_i2) const;  // both [..., C]

  CrossLayerFusion fusion;
  std::optional<Linear> proj;
};

// Runs encoders layers[0..L) (a_1..a_L) over x0 = a_0 (the encoder input). Encoders 1 and 2 take the previous
// output; encoder l >= 3 takes fuse(a_{l-3}, a_{l-1}) ("all of the encoder information, except the first and
// second encoder", reading a_0 as the encoder input). `fuse[l - 3]` fuses for encoder l (one per encoder
// from the third; an empty vector means plain chaining). Returns a_1..a_L.
std::vector<Tensor> encoder_stack_with_ecn(Tensor x0, const std::vector<std::function<Tensor(Tensor)>>& layers,
                                           const std::vector<const EncoderCrossLayer*>& fuse);

}  // namespace vkp
