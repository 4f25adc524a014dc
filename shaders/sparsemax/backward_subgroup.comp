#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Gradient of sparsemax over rows, from the forward output p: one workgroup per row (GPU-profile kernel).
//   dz_i = [p_i > 0] (dp_i - sum_{j: p_j > 0} dp_j / |{j: p_j > 0}|)
#include "index.glsl"
#include "tau_search.glsl"
#include "workgroup_reduce.glsl"
layout(local_size_x_id = 0) in;  // 32 or 64 (see sparsemax.cpp)
layout(std430, binding = 0) readonly buffer GradP { float dp[]; };
layout(std430, binding = 1) readonly buffer P { float p[]; };
layout(std430, binding = 2) writeonly buffer GradZ { float dz[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  vec2 acc = vec2(0.0);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x)
    if (p[base + c] > 0.0) acc += vec2(dp[base + c], 1.0);
  acc = workgroup_sum(acc);
  float mean = acc.x / max(acc.y, 1.0);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x)
    dz[base + c] = p[base + c] > 0.0 ? dp[base + c] - mean : 0.0;
}
