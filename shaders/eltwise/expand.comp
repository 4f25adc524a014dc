#version 450
#extension GL_GOOGLE_include_directive : require
// out = a broadcast to the output shape (the backward of a sum over axes). A one-element a (the backward of a
// mean or sum over everything) is a fill: no index arithmetic, and in blocks of eight where the count allows.
#include "index.glsl"
#include "broadcast.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool SCALAR = false;  // a has one element
layout(constant_id = 1) const bool BLOCK8 = false;  // with SCALAR: 8 elements per invocation (block8.glsl)
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(std430, binding = 1) writeonly buffer Out8 { u64vec4 y8[]; };
layout(push_constant) uniform Push { BroadcastShape shape; } pc;
void main() {
  uint i = linear_invocation();
  if (SCALAR) {
    float v = a[0];
    if (BLOCK8) {
      float vs[8] = float[8](v, v, v, v, v, v, v, v);
      y8[block8_index(i, pc.shape.count)] = pack8(vs);
      return;
    }
    if (i < pc.shape.count) y[i] = v;
    return;
  }
  if (i >= pc.shape.count) return;
  y[i] = a[broadcast_offsets(pc.shape, i).x];
}
