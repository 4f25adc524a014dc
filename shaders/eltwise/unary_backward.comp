#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/unary_backward_texels" (cmake/shaders.cmake).
// grad_x = grad_y * act'(x, y).
#include "index.glsl"
#include "activation.glsl"
#include "operands.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
FLOAT_INPUT(0, GradY, gy);
FLOAT_INPUT(1, X, x);
FLOAT_INPUT(2, Y, y);
layout(std430, binding = 3) writeonly buffer GradX { float gx[]; };
layout(push_constant) uniform Push { uint count; float alpha; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  gx[i] = LOAD(gy, i) * activate_derivative(ACT, LOAD(x, i), LOAD(y, i), pc.alpha);
}
