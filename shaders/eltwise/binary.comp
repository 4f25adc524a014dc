#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/binary_texels" (cmake/shaders.cmake).
// out = a (op) b with numpy broadcasting. OP: 0 add, 1 sub, 2 mul, 3 div. SAME_SHAPE skips index math.
#include "index.glsl"
#include "operands.glsl"
#include "broadcast.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int OP = 0;
layout(constant_id = 1) const bool SAME_SHAPE = false;
layout(constant_id = 2) const bool BLOCK8 = false;  // SAME_SHAPE only: 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, A, a);
FLOAT_INPUT(1, B, b);
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(std430, binding = 2) writeonly buffer Out8 { u64vec4 y8[]; };
layout(push_constant) uniform Push { BroadcastShape shape; } pc;
float apply(float x, float z) {
  if (OP == 0) return x + z;
  if (OP == 1) return x - z;
  if (OP == 2) return x * z;
  return x / z;
}
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.shape.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = apply(LOAD(a, 8 * i + e), LOAD(b, 8 * i + e));
    y8[i] = pack8(v);
    return;
  }
  if (i >= pc.shape.count) return;
  uvec2 off = SAME_SHAPE ? uvec2(i) : broadcast_offsets(pc.shape, i);
  y[i] = apply(LOAD(a, off.x), LOAD(b, off.y));
}
