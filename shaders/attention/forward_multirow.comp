#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "attention/forward_multirow_texels" (cmake/shaders.cmake).
// Fused softmax attention forward, CPU profile, head dimensions multiples of 8 up to 128 (multirow.glsl): a lane
// owns RQ query rows of one (b, h) and loops over the keys with an online softmax per row; each key and value row
// is loaded once per lane for all RQ rows. Saves lse = max + log(sum) per row, as forward.comp.
#include "index.glsl"
#include "attention_common.glsl"
#include "row_ops.glsl"
#include "multirow.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 5) writeonly buffer Out { float o[]; };     // [B, H, Lq, Dv]
layout(std430, binding = 6) writeonly buffer Stat { float stat[]; };  // [B, H, Lq]

void main() {
  uint bh, i0;
  if (!lane_rows(pc.lq, bh, i0)) return;
  uint b = bh / pc.heads, h = bh % pc.heads;
  float q_rows[RQ][D_REG], acc[RQ][DV_REG], m[RQ], l[RQ];
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    q_load(q_rows[t], (bh * pc.lq + min(i0 + t, pc.lq - 1)) * D);
    [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc[t][c] = 0.0;
    m[t] = kLowest;
    l[t] = 0.0;
  }
  uint k_base = bh * pc.lk * D, v_base = bh * pc.lk * DV;
  for (uint j = 0; j < pc.lk; ++j) {
    bool key_ok = key_kept(b, j);
    float dot[RQ];
    [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] = 0.0;
    [[unroll]] for (uint b8 = 0; b8 < D / 8; ++b8) {
      Floats8 w8 = k_block((k_base + j * D) / 8 + b8);
      [[unroll]] for (uint e = 0; e < 8; ++e) {
        float kv = block_float(w8, e);
        [[unroll]] for (uint t = 0; t < RQ; ++t) dot[t] += q_rows[t][b8 * 8 + e] * kv;
      }
    }
    // Online softmax by selects (kLowest is finite: a row with nothing kept yet rescales by exp(0) = 1).
    float w[RQ];
    [[unroll]] for (uint t = 0; t < RQ; ++t) {
      float s = masked_score(dot[t], b, h, min(i0 + t, pc.lq - 1), j);
      bool kept = key_ok && score_kept(s);
      float m_new = kept ? max(m[t], s) : m[t];
      float r = exp(m[t] - m_new);
      w[t] = kept ? exp(s - m_new) : 0.0;
      l[t] = l[t] * r + w[t];
      m[t] = m_new;
      [[unroll]] for (uint c = 0; c < DV_REG; ++c) acc[t][c] *= r;
    }
    [[unroll]] for (uint b8 = 0; b8 < DV / 8; ++b8) {
      Floats8 w8 = v_block((v_base + j * DV) / 8 + b8);
      [[unroll]] for (uint e = 0; e < 8; ++e) {
        float vv = block_float(w8, e);
        [[unroll]] for (uint t = 0; t < RQ; ++t) acc[t][b8 * 8 + e] += w[t] * vv;
      }
    }
  }
  [[unroll]] for (uint t = 0; t < RQ; ++t) {
    if (i0 + t >= pc.lq) break;
    uint row = bh * pc.lq + i0 + t;
    float inv = l[t] > 0.0 ? 1.0 / l[t] : 0.0;  // every key masked: zeros
    [[unroll]] for (uint c = 0; c < DV_REG; ++c) o[row * DV + c] = acc[t][c] * inv;
    stat[row] = l[t] > 0.0 ? m[t] + log(l[t]) : kMaskedScore;
  }
}
