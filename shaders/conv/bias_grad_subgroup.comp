#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Convolution bias gradient, GPU profile: db[o] = sum_{n, p} dy[n, o, p], one workgroup per output channel,
// subgroup sums combined in shared memory. Makes no assumption about the subgroup size.
#include "index.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer DY { float dy[]; };
layout(std430, binding = 1) writeonly buffer DB { float db[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;
shared float partial[256];
void main() {
  uint o = linear_workgroup();
  if (o >= pc.s.O) return;  // uniform per workgroup
  uint P = pc.s.OH * pc.s.OW;
  float acc = 0.0;
  for (uint i = gl_LocalInvocationID.x; i < pc.s.N * P; i += gl_WorkGroupSize.x)
    acc += dy[((i / P) * pc.s.O + o) * P + i % P];
  acc = subgroupAdd(acc);
  if (subgroupElect()) partial[gl_SubgroupID] = acc;
  barrier();
  if (gl_LocalInvocationID.x == 0) {
    float total = 0.0;
    for (uint s = 0; s < gl_NumSubgroups; ++s) total += partial[s];
    db[o] = total;
  }
}
