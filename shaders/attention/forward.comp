#version 450
#extension GL_GOOGLE_include_directive : require
// Fused attention forward, one invocation per (b, h, query row, chunk of output columns) (CPU-profile
// kernel): it loops over the keys with its query row and output chunk in registers.
//   softmax: one pass with a running max and sum (flash attention); saves lse = max + log(sum).
//   sparsemax: passes that recompute the scores instead of storing them: the max, the multisection bracket of
//   tau, then Michelot steps that accumulate the output as they go (see tau_search.glsl); saves tau.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
#include "../sparsemax/tau_search.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 5) writeonly buffer Out { float o[]; };     // [B, H, Lq, Dv]
layout(std430, binding = 6) writeonly buffer Stat { float stat[]; };  // [B, H, Lq]

uint b, h, i, q_base, k_base, v_base, c0, ncols;
float q_row[D_REG];  // ROWS_FIT: the query row
float acc[DV_REG];   // output columns c0 .. c0 + ncols

bool kept_score(uint j, out float s) {
  s = kLowest;
  if (!key_kept(b, j)) return false;
  uint kb = k_base + j * D;
  float dot = 0.0;
  if (ROWS_FIT) {
    dot = k_dot(q_row, kb);
  } else {
    for (uint c = 0; c < D; ++c) dot += q[q_base + c] * k[kb + c];
  }
  s = masked_score(dot, b, h, i, j);
  return score_kept(s);
}

void scale_acc(float r) {
  [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc[c] *= r;
}

void add_value(uint j, float w) {
  uint vb = v_base + j * DV;
  if (ROWS_FIT) {
    v_axpy(acc, w, vb);
  } else {
    [[unroll]] for (uint c = 0; c < DV_REG; ++c)
      if (c < ncols) acc[c] += w * v[vb + c0 + c];
  }
}

// Returns lse; the output is acc / sum (zeros when every key is masked).
float softmax_row() {
  float m = kLowest, l = 0.0;
  for (uint j = 0; j < pc.lk; ++j) {
    float s;
    if (!kept_score(j, s)) continue;
    if (s > m) {
      float r = exp(m - s);
      l *= r;
      scale_acc(r);
      m = s;
    }
    float w = exp(s - m);
    l += w;
    add_value(j, w);
  }
  scale_acc(l > 0.0 ? 1.0 / l : 0.0);
  return l > 0.0 ? m + log(l) : kMaskedScore;
}

// Returns tau; the output is in acc (zeros when every key is masked).
float sparsemax_row() {
  scale_acc(0.0);
  float m = kLowest, s;
  bool any = false;
  for (uint j = 0; j < pc.lk; ++j)
    if (kept_score(j, s)) m = max(m, s), any = true;
  if (!any) return 0.0;
  TauBracket t = tau_bracket();
  for (int pass = 0; pass < SPARSEMAX_SECTION_PASSES; ++pass) {
    tau_pass_begin(t);
    for (uint j = 0; j < pc.lk; ++j)
      if (kept_score(j, s)) tau_pass_add(t, s - m);
    tau_pass_end(t);
  }
  float tau = m + tau_start(t);
  float support = t.n_lo;
  for (uint iter = 0;; ++iter) {
    scale_acc(0.0);
    float f = 0.0, n = 0.0;
    for (uint j = 0; j < pc.lk; ++j) {
      if (!kept_score(j, s)) continue;
      float w = s - tau;
      if (w > 0.0) {
        f += w;
        n += 1.0;
        add_value(j, w);
      }
    }
    // The support size bounds the steps; n == 0 only through rounding, where stepping would divide by zero.
    if (n == support || n == 0.0 || iter >= pc.lk) break;
    tau = sparsemax_michelot_step(tau, f, n);
    support = n;
  }
  return tau;
}

void main() {
  uint invocation = linear_invocation();
  if (invocation >= pc.rows * pc.chunks) return;
  uint row = invocation % pc.rows, chunk = invocation / pc.rows;
  uint bh = row / pc.lq;
  b = bh / pc.heads;
  h = bh % pc.heads;
  i = row % pc.lq;
  q_base = row * D;
  k_base = bh * pc.lk * D;
  v_base = bh * pc.lk * DV;
  c0 = chunk * CHUNK;
  ncols = ROWS_FIT ? DV : min(CHUNK, DV - c0);
  if (ROWS_FIT) q_load(q_row, q_base);

  float row_stat = KIND == KIND_SOFTMAX ? softmax_row() : sparsemax_row();
  [[unroll]] for (uint c = 0; c < DV_REG; ++c)
    if (ROWS_FIT || c < ncols) o[row * DV + c0 + c] = acc[c];
  if (chunk == 0) stat[row] = row_stat;
}
