#version 450
#extension GL_GOOGLE_include_directive : require
// Per batch row n of scores [N, S]: the rank of token s is the number of tokens t that come before it in the
// order (score descending, then index ascending; a NaN score counts as -inf), so ranks are a permutation of
// [0, S). Tokens of rank < K are kept: index[n K + rank] = n S + s (a row of the [N S, ...] view) and
// inverse[n S + s] = n K + rank; every other token gets inverse -1. Workgroup (tile, n): scores are read through
// shared-memory tiles, so the inner loop has no storage-buffer load.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Scores { float scores[]; };
layout(std430, binding = 1) writeonly buffer Index { int index[]; };
layout(std430, binding = 2) writeonly buffer Inverse { int inverse[]; };
layout(push_constant) uniform Push { uint n; uint s; uint k; } pc;
shared float tile[64];

float key(float v) { return isnan(v) ? uintBitsToFloat(0xff800000u) : v; }

void main() {
  uint n = gl_WorkGroupID.y;
  uint s = gl_WorkGroupID.x * 64u + gl_LocalInvocationID.x;
  bool live = s < pc.s;
  float mine = live ? key(scores[n * pc.s + s]) : 0.0;
  uint rank = 0u;
  for (uint base = 0u; base < pc.s; base += 64u) {
    uint t_load = base + gl_LocalInvocationID.x;
    tile[gl_LocalInvocationID.x] = t_load < pc.s ? key(scores[n * pc.s + t_load]) : 0.0;
    barrier();
    uint count = min(64u, pc.s - base);
    for (uint i = 0u; i < count; ++i) {
      float other = tile[i];
      uint t = base + i;
      rank += (other > mine || (other == mine && t < s)) ? 1u : 0u;
    }
    barrier();
  }
  if (!live) return;
  if (rank < pc.k) {
    index[n * pc.k + rank] = int(n * pc.s + s);
    inverse[n * pc.s + s] = int(n * pc.k + rank);
  } else {
    inverse[n * pc.s + s] = -1;
  }
}
