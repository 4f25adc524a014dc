#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// y[row][j] = j < cols ? x[row][j] : 0 for j < ld (a multiple of 8): rows padded for the CPU GEMM's block
// loads. Each invocation writes one block of 8 with a single u64vec4 store (stores cost per instruction on
// lavapipe, not per byte).
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { u64vec4 y[]; };
layout(push_constant) uniform Push { uint blocks, cols, ld; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.blocks) return;
  uint row = i / (pc.ld / 8), j0 = (i - row * (pc.ld / 8)) * 8;
  float v[8];
  [[unroll]] for (uint c = 0; c < 8; ++c) v[c] = j0 + c < pc.cols ? x[row * pc.cols + min(j0 + c, pc.cols - 1)] : 0.0;
  uvec4 lo = floatBitsToUint(vec4(v[0], v[2], v[4], v[6])), hi = floatBitsToUint(vec4(v[1], v[3], v[5], v[7]));
  y[i] = u64vec4(packUint2x32(uvec2(lo.x, hi.x)), packUint2x32(uvec2(lo.y, hi.y)), packUint2x32(uvec2(lo.z, hi.z)),
                 packUint2x32(uvec2(lo.w, hi.w)));
}
