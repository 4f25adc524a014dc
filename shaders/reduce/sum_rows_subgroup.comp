#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Sum over the middle axis of [outer, R, inner]: one workgroup per output, subgroup sums combined in shared
// memory (GPU-profile kernel). Makes no assumption about the subgroup size.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint outer; uint reduce; uint inner; float scale; } pc;
shared float partial[256];
void main() {
  uint o = linear_workgroup();
  if (o >= pc.outer * pc.inner) return;  // uniform per workgroup
  uint base = (o / pc.inner) * pc.reduce * pc.inner + o % pc.inner;
  float acc = 0.0;
  for (uint r = gl_LocalInvocationID.x; r < pc.reduce; r += gl_WorkGroupSize.x) acc += x[base + r * pc.inner];
  acc = subgroupAdd(acc);
  if (subgroupElect()) partial[gl_SubgroupID] = acc;
  barrier();
  if (gl_LocalInvocationID.x == 0) {
    float total = 0.0;
    for (uint s = 0; s < gl_NumSubgroups; ++s) total += partial[s];
    y[o] = total * pc.scale;
  }
}
