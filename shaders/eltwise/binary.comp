#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "eltwise/binary_texels" (cmake/shaders.cmake).
// out = a (op) b with numpy broadcasting. OP: 0 add, 1 sub, 2 mul, 3 div. SAME_SHAPE skips index math.
#include "index.glsl"
#include "operands.glsl"
#include "broadcast.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int OP = 0;
layout(constant_id = 1) const bool SAME_SHAPE = false;
FLOAT_INPUT(0, A, a);
FLOAT_INPUT(1, B, b);
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { BroadcastShape shape; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.shape.count) return;
  uvec2 off = SAME_SHAPE ? uvec2(i) : broadcast_offsets(pc.shape, i);
  float x = LOAD(a, off.x), z = LOAD(b, off.y);
  float r;
  if (OP == 0) r = x + z;
  else if (OP == 1) r = x - z;
  else if (OP == 2) r = x * z;
  else r = x / z;
  y[i] = r;
}
