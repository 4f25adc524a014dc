#version 450
#extension GL_GOOGLE_include_directive : require
// The gradient with respect to the scores [R] of the sigmoid gate y[r] = x[r] + sigmoid(s[r]) (u[j] - x[r]):
// gs[r] = sigmoid'(s[r]) sum_c gy[r, c] (u[j, c] - x[r, c]) on kept rows (inverse[r] = j >= 0), 0 elsewhere.
// Used by both the sigmoid gate and the straight-through estimator (the same gradient at gate value 1).
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer GY { float gy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer U { float u[]; };
layout(std430, binding = 3) readonly buffer Scores { float scores[]; };
layout(std430, binding = 4) readonly buffer Inverse { int inverse[]; };
layout(std430, binding = 5) writeonly buffer GS { float gs[]; };
layout(push_constant) uniform Push { uint rows; uint c; } pc;
void main() {
  uint r = linear_invocation();
  if (r >= pc.rows) return;
  int j = inverse[r];
  uint ju = uint(max(j, 0));
  float acc = 0.0;
  for (uint col = 0u; col < pc.c; ++col) acc += gy[r * pc.c + col] * (u[ju * pc.c + col] - x[r * pc.c + col]);
  float sg = 1.0 / (1.0 + exp(-scores[r]));
  gs[r] = j >= 0 ? sg * (1.0 - sg) * acc : 0.0;
}
