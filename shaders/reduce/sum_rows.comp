#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "reduce/sum_rows_texels" (cmake/shaders.cmake).
// Sum over the middle axis of an [outer, R, inner] view: one invocation per output (CPU-profile kernel:
// lavapipe runs lanes as SIMD, so a lane-per-output loop is the fast form).
#include "index.glsl"
#include "operands.glsl"
layout(local_size_x = 64) in;
FLOAT_INPUT(0, In, x);
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint outer; uint reduce; uint inner; float scale; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.outer * pc.inner) return;
  uint base = (o / pc.inner) * pc.reduce * pc.inner + o % pc.inner;
  float acc = 0.0;
  for (uint r = 0; r < pc.reduce; ++r) acc += LOAD(x, base + r * pc.inner);
  y[o] = acc * pc.scale;
}
