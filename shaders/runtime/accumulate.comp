#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "runtime/accumulate_texels" (cmake/shaders.cmake).
// out = a + b, same shapes: sums the gradient contributions that reach one tensor.
#include "index.glsl"
#include "operands.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool BLOCK8 = false;  // 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, A, a);
FLOAT_INPUT(1, B, b);
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(std430, binding = 2) writeonly buffer Out8 { u64vec4 y8[]; };
layout(push_constant) uniform Push { uint count; } pc;
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = LOAD(a, 8 * i + e) + LOAD(b, 8 * i + e);
    y8[i] = pack8(v);
    return;
  }
  if (i < pc.count) y[i] = LOAD(a, i) + LOAD(b, i);
}
