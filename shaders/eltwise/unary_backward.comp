#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/unary_backward_texels" (cmake/shaders.cmake).
// grad_x = grad_y * act'(x, y).
#include "index.glsl"
#include "activation.glsl"
#include "block8.glsl"
#include "operands.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
layout(constant_id = 1) const bool BLOCK8 = false;  // 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, GradY, gy);
FLOAT_INPUT(1, X, x);
FLOAT_INPUT(2, Y, y);
layout(std430, binding = 3) writeonly buffer GradX { float gx[]; };
layout(std430, binding = 3) writeonly buffer GradX8 { u64vec4 gx8[]; };
layout(push_constant) uniform Push { uint count; float alpha; } pc;
float value(uint i) { return LOAD(gy, i) * activate_derivative(ACT, LOAD(x, i), LOAD(y, i), pc.alpha); }
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = value(8 * i + e);
    gx8[i] = pack8(v);
    return;
  }
  if (i < pc.count) gx[i] = value(i);
}
