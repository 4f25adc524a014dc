#version 450
#extension GL_GOOGLE_include_directive : require
// Attention backward for dK and dV, a workgroup per block of WG key rows of one (b, h), each invocation one
// key row with k_j, v_j, dK_j and dV_j in registers; tiles of q, dO and the per-row statistic and delta pass
// through shared memory (GPU-profile kernel). No atomics: each output row has one writer. The math is
// backward_key.comp's.
#include "index.glsl"
#include "attention_common.glsl"
#include "tiles.glsl"
layout(std430, binding = 5) readonly buffer GradOut { float dout[]; };
layout(std430, binding = 6) readonly buffer Stat { float stat[]; };
layout(std430, binding = 7) readonly buffer Delta { float delta[]; };
layout(std430, binding = 8) writeonly buffer GradK { float dk[]; };
layout(std430, binding = 9) writeonly buffer GradV { float dv[]; };
shared float q_tile[TILE * D];
shared float do_tile[TILE * DV];
shared float stat_tile[TILE];
shared float delta_tile[TILE];

void main() {
  uint blocks = (pc.lk + WG - 1) / WG;
  uint group = linear_workgroup();
  if (group >= (pc.rows / pc.lk) * blocks) return;  // uniform per workgroup
  uint bh = group / blocks, b = bh / pc.heads, h = bh % pc.heads;
  uint j = (group % blocks) * WG + gl_LocalInvocationID.x;
  bool has_row = j < pc.lk;
  bool kept = has_row && key_kept(b, j);
  uint row = bh * pc.lk + j;
  float k_row[D], v_row[DV], acc_k[D], acc_v[DV];
  [[unroll]] for (uint c = 0; c < D; ++c) k_row[c] = acc_k[c] = 0.0;
  [[unroll]] for (uint c = 0; c < DV; ++c) v_row[c] = acc_v[c] = 0.0;
  if (kept) {  // rows past Lk exist in the last block only as placeholders: never read them
    [[unroll]] for (uint c = 0; c < D; ++c) k_row[c] = k[row * D + c];
    [[unroll]] for (uint c = 0; c < DV; ++c) v_row[c] = v[row * DV + c];
  }

  for (uint i0 = 0; i0 < pc.lq; i0 += TILE) {
    uint count = min(TILE, pc.lq - i0), first = bh * pc.lq + i0;
    barrier();  // every invocation is done with the previous tile
    LOAD_TILE(q_tile, q, first * D, count, D);
    LOAD_TILE(do_tile, dout, first * DV, count, DV);
    if (gl_LocalInvocationID.x < count) {
      stat_tile[gl_LocalInvocationID.x] = stat[first + gl_LocalInvocationID.x];
      delta_tile[gl_LocalInvocationID.x] = delta[first + gl_LocalInvocationID.x];
    }
    barrier();
    if (!kept) continue;
    for (uint ii = 0; ii < count; ++ii) {
      float dot = 0.0;
      [[unroll]] for (uint c = 0; c < D; ++c) dot += q_tile[ii * D + c] * k_row[c];
      float s = masked_score(dot, b, h, i0 + ii, j);
      if (!score_kept(s)) continue;
      float w = attention_weight(s, stat_tile[ii]);
      if (w <= 0.0) continue;
      float dp = 0.0;
      [[unroll]] for (uint c = 0; c < DV; ++c) dp += do_tile[ii * DV + c] * v_row[c];
      float ds = score_grad(w, dp, delta_tile[ii]);
      [[unroll]] for (uint c = 0; c < DV; ++c) acc_v[c] += w * do_tile[ii * DV + c];
      [[unroll]] for (uint c = 0; c < D; ++c) acc_k[c] += ds * q_tile[ii * D + c];
    }
  }
  if (!has_row) return;
  [[unroll]] for (uint c = 0; c < D; ++c) dk[row * D + c] = acc_k[c] * pc.scale;
  [[unroll]] for (uint c = 0; c < DV; ++c) dv[row * DV + c] = acc_v[c];
}
