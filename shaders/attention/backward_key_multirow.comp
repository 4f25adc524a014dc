#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "attention/backward_key_multirow_texels" (cmake/shaders.cmake).
// Softmax attention backward for dK and dV, CPU profile, head dimensions multiples of 8 up to 128
// (multirow.glsl): a lane owns RQ key rows of one (b, h) and loops over the queries, each query and
// output-gradient row loaded once per lane for all of them. No atomics: each output element has one writer.
//   dV_j = sum_i P_ij dO_i,  dK_j = scale * sum_i dS_ij q_i,  as backward_key.comp.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
#include "multirow.glsl"
#include "operands.glsl"
layout(local_size_x = 64) in;
// dO, the row statistics and the deltas are read inside the loop over the queries: texels where q is.
#if OPERAND_TEXELS
TEXEL_ROWS(dout, 5)
#else
layout(std430, binding = 5) readonly buffer GradOut { float dout[]; };
STORAGE_ROWS(dout, 5)
#endif
DEFINE_ROW_OPS(dout, DV_REG)
FLOAT_INPUT(6, Stat, stat);
FLOAT_INPUT(7, Delta, delta);
layout(std430, binding = 8) writeonly buffer GradK { float dk[]; };
layout(std430, binding = 9) writeonly buffer GradV { float dv[]; };

void main() {
  uint bh, j0;
  if (!lane_rows(pc.lk, bh, j0)) return;
  uint b = bh / pc.heads, h = bh % pc.heads;
  float k_rows[RQ][D_REG], v_rows[RQ][DV_REG], acc_k[RQ][D_REG], acc_v[RQ][DV_REG];
  bool key_ok[RQ];
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    uint j = min(j0 + t, pc.lk - 1), row = bh * pc.lk + j;
    k_load(k_rows[t], row * D);
    v_load(v_rows[t], row * DV);
    key_ok[t] = key_kept(b, j);
    [[unroll]] for (uint c = 0; c < D_REG; ++c) acc_k[t][c] = 0.0;
    [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc_v[t][c] = 0.0;
  }
  for (uint i = 0; i < pc.lq; ++i) {
    uint qrow = bh * pc.lq + i;
    float lse = LOAD(stat, qrow), dlt = LOAD(delta, qrow);
    float q_row[D_REG], do_row[DV_REG], dot[RQ], dp[RQ];
    q_load(q_row, qrow * D);
    dout_load(do_row, qrow * DV);
    [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] = 0.0, dp[t] = 0.0;
    [[unroll]] for (uint c = 0; c < D_REG; ++c)
      [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] += q_row[c] * k_rows[t][c];
    [[unroll]] for (uint c = 0; c < DV_REG; ++c)
      [[unroll]] for (uint t = 0; t < RQ; ++t) dp[t] += do_row[c] * v_rows[t][c];
    [[unroll]] for (uint t = 0; t < RQ; ++t) {
      float s = masked_score(dot[t], b, h, i, min(j0 + t, pc.lk - 1));
      float p = key_ok[t] && score_kept(s) ? exp(s - lse) : 0.0;
      float ds = p * (dp[t] - dlt);
      [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc_v[t][c] += p * do_row[c];
      [[unroll]] for (uint c = 0; c < D_REG; ++c) acc_k[t][c] += ds * q_row[c];
    }
  }
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    if (j0 + t >= pc.lk) break;
    uint row = bh * pc.lk + j0 + t;
    [[unroll]] for (uint c = 0; c < D_REG; ++c) dk[row * D + c] = acc_k[t][c] * pc.scale;
    [[unroll]] for (uint c = 0; c < DV_REG; ++c) dv[row * DV + c] = acc_v[t][c];
  }
}
