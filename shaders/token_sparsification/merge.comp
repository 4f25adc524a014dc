#version 450
#extension GL_GOOGLE_include_directive : require
// y = x over [R, C] (R = N S) except the kept rows r (inverse[r] = j >= 0), which take the updated row u[j]:
// GATE 0 (straight-through / none): y[r] = u[j] exactly (STPose eq. 3);
// GATE 1 (sigmoid gate):            y[r] = x[r] + sigmoid(score[r]) (u[j] - x[r]).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint GATE = 0u;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) readonly buffer U { float u[]; };
layout(std430, binding = 2) readonly buffer Scores { float scores[]; };
layout(std430, binding = 3) readonly buffer Inverse { int inverse[]; };
layout(std430, binding = 4) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { uint rows; uint c; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.rows * pc.c) return;
  uint r = o / pc.c, col = o % pc.c;
  int j = inverse[r];
  float xv = x[o];
  float uv = u[uint(max(j, 0)) * pc.c + col];
  float v = uv;
  if (GATE == 1u) {
    float g = 1.0 / (1.0 + exp(-scores[r]));
    v = xv + g * (uv - xv);
  }
  y[o] = j >= 0 ? v : xv;
}
