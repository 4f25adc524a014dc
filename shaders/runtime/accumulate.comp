#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "runtime/accumulate_texels" (cmake/shaders.cmake).
// out = a + b, same shapes: sums the gradient contributions that reach one tensor.
#include "index.glsl"
#include "operands.glsl"
layout(local_size_x = 256) in;
FLOAT_INPUT(0, A, a);
FLOAT_INPUT(1, B, b);
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; } pc;
void main() {
  uint i = linear_invocation();
  if (i < pc.count) y[i] = LOAD(a, i) + LOAD(b, i);
}
