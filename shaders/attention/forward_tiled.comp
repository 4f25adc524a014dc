#version 450
#extension GL_GOOGLE_include_directive : require
// Fused attention forward, a workgroup per block of WG query rows of one (b, h), each invocation one query
// row with its output in registers; K and V tiles pass through shared memory (GPU-profile kernel). The math
// is forward.comp's: one online-softmax pass, or sparsemax's passes (max, bracket, Michelot steps), with the
// Michelot loop kept uniform over the workgroup until every row has converged.
#include "index.glsl"
#include "attention_common.glsl"
#include "tiles.glsl"
#include "../sparsemax/tau_search.glsl"
layout(std430, binding = 5) writeonly buffer Out { float o[]; };     // [B, H, Lq, Dv]
layout(std430, binding = 6) writeonly buffer Stat { float stat[]; };  // [B, H, Lq]
shared float k_tile[TILE * D];
shared float v_tile[TILE * DV];

uint b, h, i, k_base, v_base;
bool has_row;  // this invocation's query row exists (the last block may be partial)
float q_row[D];
float acc[DV];

// Tile rows [j0, j0 + count) of K (and of V when with_values), between barriers.
void load_tile(uint j0, uint count, bool with_values) {
  barrier();  // every invocation is done with the previous tile
  LOAD_TILE(k_tile, k, k_base + j0 * D, count, D);
  if (with_values) LOAD_TILE(v_tile, v, v_base + j0 * DV, count, DV);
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

void scale_acc(float r) {
  [[unroll]] for (uint c = 0; c < DV; ++c) acc[c] *= r;
}

void add_value(uint jj, float w) {
  [[unroll]] for (uint c = 0; c < DV; ++c) acc[c] += w * v_tile[jj * DV + c];
}

float softmax_row() {
  float m = kLowest, l = 0.0, s;
  for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
    uint count = min(TILE, pc.lk - j0);
    load_tile(j0, count, true);
    if (!has_row) continue;
    for (uint jj = 0; jj < count; ++jj) {
      if (!kept_score(jj, j0 + jj, s)) continue;
      if (s > m) {
        float r = exp(m - s);
        l *= r;
        scale_acc(r);
        m = s;
      }
      float w = exp(s - m);
      l += w;
      add_value(jj, w);
    }
  }
  scale_acc(l > 0.0 ? 1.0 / l : 0.0);
  return l > 0.0 ? m + log(l) : kMaskedScore;
}

float sparsemax_row() {
  scale_acc(0.0);
  float m = kLowest, s;
  bool any = false;
  for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
    uint count = min(TILE, pc.lk - j0);
    load_tile(j0, count, false);
    if (!has_row) continue;
    for (uint jj = 0; jj < count; ++jj)
      if (kept_score(jj, j0 + jj, s)) m = max(m, s), any = true;
  }
  bool searching = has_row && any;
  TauBracket t = tau_bracket();
  for (int pass = 0; pass < SPARSEMAX_SECTION_PASSES; ++pass) {
    tau_pass_begin(t);
    for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
      uint count = min(TILE, pc.lk - j0);
      load_tile(j0, count, false);
      if (!searching) continue;
      for (uint jj = 0; jj < count; ++jj)
        if (kept_score(jj, j0 + jj, s)) tau_pass_add(t, s - m);
    }
    tau_pass_end(t);
  }
  float tau = searching ? m + tau_start(t) : 0.0;
  float support = t.n_lo;
  for (uint iter = 0; workgroup_any(searching); ++iter) {
    float f = 0.0, n = 0.0;
    if (searching) scale_acc(0.0);
    for (uint j0 = 0; j0 < pc.lk; j0 += TILE) {
      uint count = min(TILE, pc.lk - j0);
      load_tile(j0, count, true);
      if (!searching) continue;
      for (uint jj = 0; jj < count; ++jj) {
        if (!kept_score(jj, j0 + jj, s)) continue;
        float w = s - tau;
        if (w > 0.0) {
          f += w;
          n += 1.0;
          add_value(jj, w);
        }
      }
    }
    if (!searching) continue;
    if (n == support || n == 0.0 || iter >= pc.lk) searching = false;  // see forward.comp
    else tau = sparsemax_michelot_step(tau, f, n), support = n;
  }
  return tau;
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
  [[unroll]] for (uint c = 0; c < D; ++c) q_row[c] = 0.0;
  if (has_row)  // rows past Lq exist in the last block only as placeholders: never read them
    [[unroll]] for (uint c = 0; c < D; ++c) q_row[c] = q[row * D + c];

  float row_stat = KIND == KIND_SOFTMAX ? softmax_row() : sparsemax_row();
  if (!has_row) return;
  [[unroll]] for (uint c = 0; c < DV; ++c) o[row * DV + c] = acc[c];
  stat[row] = row_stat;
}
