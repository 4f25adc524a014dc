#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of crop-resize with respect to the image, one invocation per image element: it gathers, in ascending
// output order, weight * gy from the outputs whose taps include it. The candidate range per axis comes from
// inverting the sample position (with a margin of one each side); tap_weight then decides exactly, with the
// forward's own arithmetic. Deterministic, no atomics.
#include "index.glsl"
#include "crop_resize.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradOut { float gy[]; };
layout(std430, binding = 2) writeonly buffer GradImage { float gx[]; };

// Outputs [first, end) along an axis that may read pixel i: sample positions in [i - 1, i + 1).
uvec2 readers(float start, float size, uint count, int i) {
  float step = size / float(count);
  float first = (float(i) - 1.0 - (start - 0.5)) / step - 0.5, last = (float(i) + 1.0 - (start - 0.5)) / step - 0.5;
  first = clamp(floor(first) - 1.0, 0.0, float(count));
  last = clamp(ceil(last) + 2.0, 0.0, float(count));
  return uvec2(first, last);
}

void main() {
  uint e = linear_invocation();
  if (e >= pc.items * pc.channels * pc.in_h * pc.in_w) return;
  int ix = int(e % pc.in_w), iy = int((e / pc.in_w) % pc.in_h);
  uint plane = e / (pc.in_w * pc.in_h);
  vec4 c = crops[plane / pc.channels];
  uvec2 rows = readers(c.y, c.w, pc.out_h, iy), cols = readers(c.x, c.z, pc.out_w, ix);
  float acc = 0.0;
  for (uint oy = rows.x; oy < rows.y; ++oy) {
    float wy = tap_weight(sample_position(c.y, c.w, oy, pc.out_h), iy);
    uint row = (plane * pc.out_h + oy) * pc.out_w;
    float along = 0.0;
    for (uint ox = cols.x; ox < cols.y; ++ox)
      along += tap_weight(sample_position(c.x, c.z, ox, pc.out_w), ix) * gy[row + ox];
    acc += wy * along;
  }
  gx[e] = acc;
}
