#version 450
#extension GL_GOOGLE_include_directive : require
// y[row][j] = j < cols ? x[row][j] : 0 for j < ld: rows padded to a multiple of 8 for the CPU GEMM's block loads.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { uint count, cols, ld; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint row = i / pc.ld, j = i - row * pc.ld;
  y[i] = j < pc.cols ? x[row * pc.cols + j] : 0.0;
}
