#version 450
#extension GL_GOOGLE_include_directive : require
// out = a broadcast to the output shape (the backward of a sum over axes).
#include "index.glsl"
#include "broadcast.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { BroadcastShape shape; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.shape.count) return;
  y[i] = a[broadcast_offsets(pc.shape, i).x];
}
