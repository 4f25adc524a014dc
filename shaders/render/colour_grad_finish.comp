#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per (vertex, channel): the fixed-point sum of render/render_backward.comp as a float
// (colour_fixed_point.glsl); NaN everywhere when dL/d rgb held a NaN or an infinity.
#include "render_common.glsl"
#include "colour_fixed_point.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const uint VALUES = 1;  // vertices * 3

layout(std430, binding = 0) readonly buffer Accumulator { uvec2 accumulator[]; };  // [vertices, 3] (low, high)
layout(std430, binding = 1) readonly buffer Largest { uint largest[]; };
layout(std430, binding = 2) writeonly buffer ColourGrad { float colour_grad[]; };  // [vertices, 3]

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= VALUES) return;
  float m = uintBitsToFloat(largest[0]);
  colour_grad[i] = isnan(m) || isinf(m) ? uintBitsToFloat(0x7fc00000u) : fixed_value(accumulator[i], colour_exponent(m));
}
