#version 450
#extension GL_GOOGLE_include_directive : require
// Convolution bias gradient, CPU profile: db[o] = sum_{n, p} dy[n, o, p], one invocation per output channel
// (lavapipe runs lanes as SIMD; a loop per lane is its fast form).
#include "index.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 8) in;
layout(std430, binding = 0) readonly buffer DY { float dy[]; };
layout(std430, binding = 1) writeonly buffer DB { float db[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.s.O) return;
  uint P = pc.s.OH * pc.s.OW;
  float acc = 0.0;
  for (uint n = 0; n < pc.s.N; ++n)
    for (uint p = 0; p < P; ++p) acc += dy[(n * pc.s.O + o) * P + p];
  db[o] = acc;
}
