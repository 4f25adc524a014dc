#version 450
#extension GL_GOOGLE_include_directive : require
// Zeroes the per-vertex colour gradient's fixed-point words and the largest |dL/d rgb| before
// render/render_backward_clear.comp and render/render_backward.comp fill them (see colour_fixed_point.glsl).
layout(local_size_x = 64) in;
layout(constant_id = 0) const uint WORDS = 1;

layout(std430, binding = 0) writeonly buffer Accumulator { uint accumulator[]; };  // [vertices, 3, 2]
layout(std430, binding = 1) writeonly buffer Largest { uint largest[]; };          // [1]: float bits

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i < WORDS) accumulator[i] = 0u;
  if (i == 0u) largest[0] = 0u;
}
