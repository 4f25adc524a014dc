#version 450
#extension GL_GOOGLE_include_directive : require
// Attention backward for dK and dV, one invocation per (b, h, key row, chunk of columns) (CPU-profile kernel),
// looping over the queries: no atomics, each output element has one writer. Chunk c covers columns
// c * CHUNK .. of both dK and dV.
//   dV_j = sum_i P_ij dO_i,  dK_j = scale * sum_i dS_ij q_i
// with P_ij recomputed from the saved row statistic and dS_ij from the delta of backward_query.comp.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 5) readonly buffer GradOut { float dout[]; };
layout(std430, binding = 6) readonly buffer Stat { float stat[]; };
layout(std430, binding = 7) readonly buffer Delta { float delta[]; };
layout(std430, binding = 8) writeonly buffer GradK { float dk[]; };
layout(std430, binding = 9) writeonly buffer GradV { float dv[]; };
STORAGE_ROWS(dout, 5)
DEFINE_ROW_OPS(dout, DV_REG)

void main() {
  uint invocation = linear_invocation();
  if (invocation >= pc.rows * pc.chunks) return;
  uint row = invocation % pc.rows, chunk = invocation / pc.rows;
  uint bh = row / pc.lk, b = bh / pc.heads, h = bh % pc.heads, j = row % pc.lk;
  uint k_base = row * D, v_base = row * DV;
  // Chunks run over the wider of dK and dV: the narrower one may have no columns in a later chunk.
  uint c0 = chunk * CHUNK;
  uint nk = ROWS_FIT ? D : (D > c0 ? min(CHUNK, D - c0) : 0);
  uint nv = ROWS_FIT ? DV : (DV > c0 ? min(CHUNK, DV - c0) : 0);
  float k_row[D_REG], v_row[DV_REG];  // ROWS_FIT: this key's rows
  float q_row[D_REG], do_row[DV_REG];  // ROWS_FIT: the current query's rows
  float acc_k[D_REG], acc_v[DV_REG];
  [[unroll]] for (uint c = 0; c < D_REG; ++c) acc_k[c] = 0.0;
  [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc_v[c] = 0.0;
  if (ROWS_FIT) {
    k_load(k_row, k_base);
    v_load(v_row, v_base);
  }

  if (key_kept(b, j)) {
    for (uint i = 0; i < pc.lq; ++i) {
      uint qrow = bh * pc.lq + i;
      uint qb = qrow * D, ob = qrow * DV;
      float dot = 0.0;
      if (ROWS_FIT) {
        q_load(q_row, qb);
        [[unroll]] for (uint c = 0; c < D_REG; ++c) dot += q_row[c] * k_row[c];
      } else {
        for (uint c = 0; c < D; ++c) dot += q[qb + c] * k[k_base + c];
      }
      float s = masked_score(dot, b, h, i, j);
      if (!score_kept(s)) continue;
      float w = attention_weight(s, stat[qrow]);
      if (w <= 0.0) continue;
      float dp = 0.0;
      if (ROWS_FIT) {
        dout_load(do_row, ob);
        [[unroll]] for (uint c = 0; c < DV_REG; ++c) dp += do_row[c] * v_row[c];
      } else {
        for (uint c = 0; c < DV; ++c) dp += dout[ob + c] * v[v_base + c];
      }
      float ds = score_grad(w, dp, delta[qrow]);
      if (ROWS_FIT) {
        [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc_v[c] += w * do_row[c];
        [[unroll]] for (uint c = 0; c < D_REG; ++c) acc_k[c] += ds * q_row[c];
      } else {
        [[unroll]] for (uint c = 0; c < DV_REG; ++c)
          if (c < nv) acc_v[c] += w * dout[ob + c0 + c];
        [[unroll]] for (uint c = 0; c < D_REG; ++c)
          if (c < nk) acc_k[c] += ds * q[qb + c0 + c];
      }
    }
  }
  [[unroll]] for (uint c = 0; c < D_REG; ++c)
    if (ROWS_FIT || c < nk) dk[k_base + c0 + c] = acc_k[c] * pc.scale;
  [[unroll]] for (uint c = 0; c < DV_REG; ++c)
    if (ROWS_FIT || c < nv) dv[v_base + c0 + c] = acc_v[c];
}
