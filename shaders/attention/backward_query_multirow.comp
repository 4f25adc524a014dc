#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "attention/backward_query_multirow_texels" (cmake/shaders.cmake).
// Softmax attention backward for dQ, CPU profile, head dimensions multiples of 8 up to 128 (multirow.glsl): a
// lane owns RQ query rows of one (b, h); each key and value row is loaded once per lane for all of them.
// As backward_query.comp: the scores are recomputed from q, k and the row's lse,
//   dQ_i = scale * sum_j dS_ij k_j,  dS_ij = P_ij (dO_i . v_j - delta_i),  delta_i = dO_i . O_i,
// delta is written for the dK / dV kernel and, with WRITE_DS, dS for the gradient of a learned additive mask.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
layout(constant_id = 5) const bool WRITE_DS = false;
#include "multirow.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 5) readonly buffer Out { float o[]; };
layout(std430, binding = 6) readonly buffer GradOut { float dout[]; };
layout(std430, binding = 7) readonly buffer Stat { float stat[]; };
layout(std430, binding = 8) writeonly buffer GradQ { float dq[]; };
layout(std430, binding = 9) writeonly buffer Delta { float delta_out[]; };
layout(std430, binding = 10) writeonly buffer GradScore { float ds_out[]; };  // [B, H, Lq, Lk], WRITE_DS only
// o and dO are read once per row, before the loop: storage buffers in both variants.
STORAGE_ROWS(o, 5)
STORAGE_ROWS(dout, 6)
DEFINE_ROW_OPS(o, DV_REG)
DEFINE_ROW_OPS(dout, DV_REG)

void main() {
  uint bh, i0;
  if (!lane_rows(pc.lq, bh, i0)) return;
  uint b = bh / pc.heads, h = bh % pc.heads;
  float q_rows[RQ][D_REG], do_rows[RQ][DV_REG], acc[RQ][D_REG], lse[RQ], delta[RQ];
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    uint row = bh * pc.lq + min(i0 + t, pc.lq - 1);
    q_load(q_rows[t], row * D);
    dout_load(do_rows[t], row * DV);
    delta[t] = o_dot(do_rows[t], row * DV);
    lse[t] = stat[row];
    [[unroll]] for (uint c = 0; c < D_REG; ++c) acc[t][c] = 0.0;
  }
  uint k_base = bh * pc.lk * D, v_base = bh * pc.lk * DV;
  for (uint j = 0; j < pc.lk; ++j) {
    bool key_ok = key_kept(b, j);
    float k_row[D_REG], dot[RQ], dp[RQ];
    k_load(k_row, k_base + j * D);
    [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] = 0.0, dp[t] = 0.0;
    [[unroll]] for (uint c = 0; c < D_REG; ++c)
      [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] += q_rows[t][c] * k_row[c];
    [[unroll]] for (uint b8 = 0; b8 < DV / 8; ++b8) {
      Floats8 w8 = v_block((v_base + j * DV) / 8 + b8);
      [[unroll]] for (uint e = 0; e < 8; ++e) {
        float vv = block_float(w8, e);
        [[unroll]] for (uint t = 0; t < RQ; ++t) dp[t] += do_rows[t][b8 * 8 + e] * vv;
      }
    }
    [[unroll]] for (uint t = 0; t < RQ; ++t) {
      float s = masked_score(dot[t], b, h, min(i0 + t, pc.lq - 1), j);
      float ds = key_ok && score_kept(s) ? exp(s - lse[t]) * (dp[t] - delta[t]) : 0.0;
      [[unroll]] for (uint c = 0; c < D_REG; ++c) acc[t][c] += ds * k_row[c];
      if (WRITE_DS && i0 + t < pc.lq) ds_out[(bh * pc.lq + i0 + t) * pc.lk + j] = ds;
    }
  }
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    if (i0 + t >= pc.lq) break;
    uint row = bh * pc.lq + i0 + t;
    [[unroll]] for (uint c = 0; c < D_REG; ++c) dq[row * D + c] = acc[t][c] * pc.scale;
    delta_out[row] = delta[t];
  }
}
