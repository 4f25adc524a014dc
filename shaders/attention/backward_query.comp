#version 450
#extension GL_GOOGLE_include_directive : require
// Attention backward for dQ, one invocation per (b, h, query row, chunk of dQ columns) (CPU-profile kernel).
// The scores are recomputed from q, k and the row's saved statistic; nothing Lq x Lk is stored.
//   dQ_i = scale * sum_j dS_ij k_j,  dS_ij = dL/d score_ij (score_grad in attention_common.glsl)
// Also writes the row's delta for the dK / dV kernel (softmax: dO_i . O_i; sparsemax: the mean of
// dP_ij = dO_i . v_j over the row's support, one extra pass) and, with WRITE_DS, dS itself for the gradient
// of a learned additive mask.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
layout(constant_id = 5) const bool WRITE_DS = false;
layout(local_size_x = 64) in;
layout(std430, binding = 5) readonly buffer Out { float o[]; };
layout(std430, binding = 6) readonly buffer GradOut { float dout[]; };
layout(std430, binding = 7) readonly buffer Stat { float stat[]; };
layout(std430, binding = 8) writeonly buffer GradQ { float dq[]; };
layout(std430, binding = 9) writeonly buffer Delta { float delta_out[]; };
layout(std430, binding = 10) writeonly buffer GradScore { float ds_out[]; };  // [B, H, Lq, Lk], WRITE_DS only
STORAGE_ROWS(dout, 6)
DEFINE_ROW_OPS(dout, DV_REG)

uint b, h, i, row, q_base, k_base, v_base;
float q_row[D_REG], do_row[DV_REG];  // ROWS_FIT: the query row and its output gradient
float k_row[D_REG];                  // ROWS_FIT: the last key row scored

bool kept_score(uint j, out float s) {
  s = kLowest;
  if (!key_kept(b, j)) return false;
  uint kb = k_base + j * D;
  float dot = 0.0;
  if (ROWS_FIT) {
    k_load(k_row, kb);
    [[unroll]] for (uint c = 0; c < D_REG; ++c) dot += q_row[c] * k_row[c];
  } else {
    for (uint c = 0; c < D; ++c) dot += q[q_base + c] * k[kb + c];
  }
  s = masked_score(dot, b, h, i, j);
  return score_kept(s);
}

float grad_weight(uint j) {  // dP_ij = dO_i . v_j
  uint vb = v_base + j * DV;
  if (ROWS_FIT) return v_dot(do_row, vb);
  float dot = 0.0;
  for (uint c = 0; c < DV; ++c) dot += dout[row * DV + c] * v[vb + c];
  return dot;
}

void main() {
  uint invocation = linear_invocation();
  if (invocation >= pc.rows * pc.chunks) return;
  row = invocation % pc.rows;
  uint chunk = invocation / pc.rows;
  uint bh = row / pc.lq;
  b = bh / pc.heads;
  h = bh % pc.heads;
  i = row % pc.lq;
  q_base = row * D;
  k_base = bh * pc.lk * D;
  v_base = bh * pc.lk * DV;
  uint c0 = chunk * CHUNK, ncols = ROWS_FIT ? D : min(CHUNK, D - c0);
  if (ROWS_FIT) {
    q_load(q_row, q_base);
    dout_load(do_row, row * DV);
  }
  float row_stat = stat[row];

  float delta = 0.0, s;
  if (KIND == KIND_SOFTMAX) {
    for (uint c = 0; c < DV; ++c) delta += dout[row * DV + c] * o[row * DV + c];
  } else {
    float n = 0.0;
    for (uint j = 0; j < pc.lk; ++j)
      if (kept_score(j, s) && attention_weight(s, row_stat) > 0.0) delta += grad_weight(j), n += 1.0;
    delta /= max(n, 1.0);
  }

  float acc[D_REG];
  [[unroll]] for (uint c = 0; c < D_REG; ++c) acc[c] = 0.0;
  for (uint j = 0; j < pc.lk; ++j) {
    float ds = 0.0;
    if (kept_score(j, s)) {
      float w = attention_weight(s, row_stat);
      if (w > 0.0) {
        ds = score_grad(w, grad_weight(j), delta);
        if (ROWS_FIT) {
          [[unroll]] for (uint c = 0; c < D_REG; ++c) acc[c] += ds * k_row[c];
        } else {
          uint kb = k_base + j * D + c0;
          [[unroll]] for (uint c = 0; c < D_REG; ++c)
            if (c < ncols) acc[c] += ds * k[kb + c];
        }
      }
    }
    if (WRITE_DS && chunk == 0) ds_out[row * pc.lk + j] = ds;
  }
  [[unroll]] for (uint c = 0; c < D_REG; ++c)
    if (ROWS_FIT || c < ncols) dq[row * D + c0 + c] = acc[c] * pc.scale;
  if (chunk == 0) delta_out[row] = delta;
}
