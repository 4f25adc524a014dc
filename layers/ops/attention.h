#pragma once
// Scaled dot-product attention as fused kernels (softmax or sparsemax weights), and nn.MultiheadAttention.
//
// Masking convention (both masks optional):
//   key_padding_mask [B, Lk], f32: 0 masks key j for every query of batch entry b, any other value keeps it.
//     (PyTorch's boolean key_padding_mask has the opposite sense: there True means "ignore".)
//   additive_mask: added to the scaled scores; shape [Lq, Lk], or anything that broadcasts to [B, H, Lq, Lk]
//     (numpy rules), or [B*H, Lq, Lk] as nn.MultiheadAttention's 3-D attn_mask. A score at or below -1e30
//     after adding it (-inf included) counts as masked. When the mask requires a gradient (a learned bias)
//     the backward materializes d(score) once to reduce it onto the mask's shape.
// A masked key gets weight exactly 0: kernels never exponentiate -inf. A query row whose keys are all masked
// outputs zeros and passes zero gradients (PyTorch gives NaN there).
#include <cstdint>
#include <string>

#include "runtime/graph.h"
#include "runtime/tensor.h"

namespace vkp {

enum class AttentionKind {
  Softmax,    // softmax(Q K^T * scale + mask) V
  Sparsemax,  // sparsemax(Q K^T * scale + mask) V: PoseLecTr's spatial feature attention (the PoseLecTr paper)
};

struct AttentionOptions {
  float scale = 0.0f;       // 0: 1 / sqrt(D)
  Tensor key_padding_mask;  // [B, Lk] or invalid
  Tensor additive_mask;     // see above, or invalid
  AttentionKind kind = AttentionKind::Softmax;
};

// q [B, H, Lq, D], k [B, H, Lk, D], v [B, H, Lk, Dv] -> [B, H, Lq, Dv]. One fused pass per query row computes
// the scores, their normalization (online softmax; sparsemax's threshold tau) and the weighted sum of V; only
// the per-row log-sum-exp (softmax) or tau (sparsemax) is kept for the backward, which recomputes the scores
// in a kernel per query row (dQ) and one per key row (dK, dV): deterministic, no atomics, no Lq x Lk matrix.
// Kernels: CPU profile, an invocation per query (or key) row with the row in registers (softmax with head
// dimensions that are multiples of 8 up to 128: an invocation per 2-4 rows, so that each row of the other side
// it loads serves all of them, the *_multirow kernels); GPU profile, a workgroup
// per block of 32 rows with K / V (or Q / dO) tiles in shared memory. D and Dv are specialization constants;
// up to 128 each the rows stay in registers, wider heads take a slower per-row path (on either profile).
Tensor scaled_dot_product_attention(Tensor q, Tensor k, Tensor v, AttentionOptions opts = {});

// nn.MultiheadAttention with batch_first=True (Vaswani et al. 2017, section 3.2.2): query [B, Lq, E], key and
// value [B, Lk, E] (kdim = vdim = E), in_proj_weight [3E, E] holding W_q, W_k, W_v, out_proj [E, E]. Self
// attention (query, key and value the same tensor) projects with one GEMM. No dropout, no attention weights
// returned. key_padding_mask and attn_mask follow the convention above (attn_mask is the additive mask).
class MultiheadAttention {
 public:
  // Declares <name>.in_proj_weight, .in_proj_bias, .out_proj.weight, .out_proj.bias with PyTorch's
  // initialization (xavier-uniform in_proj, zero biases, U(+-1/sqrt(E)) out_proj weight).
  MultiheadAttention(Graph& g, const std::string& name, int64_t embed_dim, int64_t num_heads, bool bias = true,
                     AttentionKind kind = AttentionKind::Softmax);
  // Over existing tensors (loaded weights, test constants); either bias may be invalid.
  MultiheadAttention(int64_t num_heads, Tensor in_proj_weight, Tensor in_proj_bias, Tensor out_proj_weight,
                     Tensor out_proj_bias, AttentionKind kind = AttentionKind::Softmax);

  Tensor operator()(Tensor query, Tensor key, Tensor value, Tensor key_padding_mask = {}, Tensor attn_mask = {}) const;

  int64_t embed_dim = 0, num_heads = 0;
  AttentionKind kind = AttentionKind::Softmax;
  Tensor in_proj_weight, in_proj_bias, out_proj_weight, out_proj_bias;
};

}  // namespace vkp
