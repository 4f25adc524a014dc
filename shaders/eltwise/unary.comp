#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/unary_texels" (cmake/shaders.cmake).
// out = act(x) (ACT from activation.glsl), or out = alpha * x + beta for ACT = -1 (scale).
#include "index.glsl"
#include "operands.glsl"
#include "activation.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
layout(constant_id = 1) const bool BLOCK8 = false;  // 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, In, x);
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(std430, binding = 1) writeonly buffer Out8 { u64vec4 y8[]; };
layout(push_constant) uniform Push { uint count; float alpha; float beta; } pc;
float value(uint i) { return ACT < 0 ? pc.alpha * LOAD(x, i) + pc.beta : activate(ACT, LOAD(x, i), pc.alpha); }
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = value(8 * i + e);
    y8[i] = pack8(v);
    return;
  }
  if (i < pc.count) y[i] = value(i);
}
