#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/unary_texels" (cmake/shaders.cmake).
// out = act(x) (ACT from activation.glsl), or out = alpha * x + beta for ACT = -1 (scale).
#include "index.glsl"
#include "operands.glsl"
#include "activation.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
FLOAT_INPUT(0, In, x);
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; float alpha; float beta; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  y[i] = ACT < 0 ? pc.alpha * LOAD(x, i) + pc.beta : activate(ACT, LOAD(x, i), pc.alpha);
}
