#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Sparsemax over rows of length `cols`: one workgroup per row (GPU-profile kernel), the same passes as the
// per-row kernel (max, multisection bracket, Michelot steps) with each pass's sums reduced over the
// workgroup, so every decision is uniform. Makes no assumption about the subgroup size.
#include "index.glsl"
#include "tau_search.glsl"
#include "workgroup_reduce.glsl"
layout(local_size_x_id = 0) in;  // 32 or 64 (see sparsemax.cpp)
layout(std430, binding = 0) readonly buffer In { float z[]; };
layout(std430, binding = 1) writeonly buffer Out { float p[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
// Finite, so that an invocation that saw no element never produces inf - inf.
const float kLowest = -3.402823466e38;
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  uint first = gl_LocalInvocationID.x, stride = gl_WorkGroupSize.x;
  float m = kLowest;
  for (uint c = first; c < pc.cols; c += stride) m = max(m, z[base + c]);
  m = workgroup_max(m);

  TauBracket t = tau_bracket();
  for (int pass = 0; pass < SPARSEMAX_SECTION_PASSES; ++pass) {
    tau_pass_begin(t);
    for (uint c = first; c < pc.cols; c += stride) tau_pass_add(t, z[base + c] - m);
    workgroup_sum_bracket(t);
    tau_pass_end(t);
  }

  float tau = tau_start(t);
  float support = t.n_lo;
  for (uint iter = 0;; ++iter) {
    vec2 fn = vec2(0.0);
    for (uint c = first; c < pc.cols; c += stride) {
      float d = (z[base + c] - m) - tau;
      if (d > 0.0) fn += vec2(d, 1.0);
      p[base + c] = max(d, 0.0);
    }
    fn = workgroup_sum(fn);
    if (fn.y == support || fn.y == 0.0 || iter >= pc.cols) break;  // see forward.comp
    tau = sparsemax_michelot_step(tau, fn.x, fn.y);
    support = fn.y;
  }
}
