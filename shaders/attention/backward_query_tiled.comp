#version 450
#extension GL_GOOGLE_include_directive : require
// Attention backward for dQ, a workgroup per block of WG query rows of one (b, h), each invocation one query
// row with q_i, dO_i and dQ_i in registers; K and V tiles pass through shared memory (GPU-profile kernel).
// The math, the delta it writes for the dK / dV kernel and WRITE_DS are backward_query.comp's.
#include "index.glsl"
#include "attention_common.glsl"
#include "tiles.glsl"
layout(constant_id = 7) const bool WRITE_DS = false;
layout(std430, binding = 5) readonly buffer Out { float o[]; };
layout(std430, binding = 6) readonly buffer GradOut { float dout[]; };
layout(std430, binding = 7) readonly buffer Stat { float stat[]; };
layout(std430, binding = 8) writeonly buffer GradQ { float dq[]; };
layout(std430, binding = 9) writeonly buffer Delta { float delta_out[]; };
layout(std430, binding = 10) writeonly buffer GradScore { float ds_out[]; };  // [B, H, Lq, Lk], WRITE_DS only
shared float k_tile[TILE * D];
shared float v_tile[TILE * DV];

uint b, h, i, k_base, v_base;
bool has_row;
float q_row[D];
float do_row[DV];

void load_tile(uint j0, uint count) {
  barrier();
  LOAD_TILE(k_tile, k, k_base + j0 * D, count, D);
  LOAD_TILE(v_tile, v, v_base + j0 * DV, count, DV);
  barrier();
}

bool kept_score(uint jj, uint j, out float s) {
  s = kLowest;
  if (!key_kept(b, j)) return false;
  float dot = 0.0;
  [[unroll]] for (uint c = 0; c < D; ++c) dot += q_row[c] * k_tile[jj * D + c];
  s = masked_score(dot, b, h, i, j);
  return score_kept(s);
}

float grad_weight(uint jj) {
  float dot = 0.0;
  [[unroll]] for (uint c = 0; c < DV; ++c) dot += do_row[c] * v_tile[jj * DV + c];
  return dot;
}

void main() {
  uint blocks = (pc.lq + WG - 1) / WG;
  uint group = linear_workgroup();
  if (group >= (pc.rows / pc.lq) * blocks) return;  // uniform per workgroup
  uint bh = group / blocks;
  b = bh / pc.heads;
  h = bh % pc.heads;
  i = (group % blocks) * WG + gl_LocalInvocationID.x;
  has_row = i < pc.lq;
  uint row = bh * pc.lq + i;
  k_base = bh * pc.lk * D;
  v_base = bh * pc.lk * DV;
  float row_stat = 0.0;
  [[unroll]] for (uint c = 0; c < D; ++c) q_row[c] = 0.0;
  [[unroll]] for (uint c = 0; c < DV; ++c) do_row[c] = 0.0;
  if (has_row) {  // rows past Lq exist in the last block only as placeholders: never read them
    [[unroll]] for (uint c = 0; c < D; ++c) q_row[c] = q[row * D + c];
    [[unroll]] for (uint c = 0; c < DV; ++c) do_row[c] = dout[row * DV + c];
    row_stat = stat[row];
  }

  float delta = 0.0, s;
  if (KIND == KIND_SOFTMAX) {
    if (has_row)
      [[unroll]] for (uint c = 0; c < DV; ++c) delta += do_row[c] * o[row * DV + c];
  } else {
    float n = 0.0;
    for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
      uint count = min(TILE, pc.lk - j0);
      load_tile(j0, count);
      if (!has_row) continue;
      for (uint jj = 0; jj < count; ++jj)
        if (kept_score(jj, j0 + jj, s) && attention_weight(s, row_stat) > 0.0) delta += grad_weight(jj), n += 1.0;
    }
    delta /= max(n, 1.0);
  }

  float acc[D];
  [[unroll]] for (uint c = 0; c < D; ++c) acc[c] = 0.0;
  for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
    uint count = min(TILE, pc.lk - j0);
    load_tile(j0, count);
    if (!has_row) continue;
    for (uint jj = 0; jj < count; ++jj) {
      float ds = 0.0;
      if (kept_score(jj, j0 + jj, s)) {
        float w = attention_weight(s, row_stat);
        if (w > 0.0) {
          ds = score_grad(w, grad_weight(jj), delta);
          [[unroll]] for (uint c = 0; c < D; ++c) acc[c] += ds * k_tile[jj * D + c];
        }
      }
      if (WRITE_DS) ds_out[row * pc.lk + j0 + jj] = ds;
    }
  }
  if (!has_row) return;
  [[unroll]] for (uint c = 0; c < D; ++c) dq[row * D + c] = acc[c] * pc.scale;
  delta_out[row] = delta;
}
