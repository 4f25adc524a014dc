#version 450
#extension GL_GOOGLE_include_directive : require
// First pass of the global gradient norm: workgroup w sums the squares of x[w * 256 * ITEMS, ...) (lanes
// stride by 256 so neighbouring lanes read neighbouring floats) and writes partial[out_base + w].
// A shared-memory tree rather than subgroup ops: the result must not depend on the subgroup size, and the
// pass is a negligible part of a step on either profile.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint ITEMS = 16;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { uint count; uint groups; uint out_base; } pc;
shared float sums[256];
void main() {
  uint w = linear_workgroup();
  if (w >= pc.groups) return;  // the folded grid's spare workgroups (uniform per workgroup)
  uint lane = gl_LocalInvocationID.x;
  uint base = w * 256u * ITEMS + lane;
  float acc = 0.0;
  for (uint k = 0; k < ITEMS; ++k) {
    uint i = base + k * 256u;
    if (i < pc.count) acc += x[i] * x[i];
  }
  sums[lane] = acc;
  barrier();
  for (uint s = 128; s > 0; s >>= 1) {
    if (lane < s) sums[lane] += sums[lane + s];
    barrier();
  }
  if (lane == 0) partial[pc.out_base + w] = sums[0];
}
