#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of the bilinear resize, one invocation per input element: it gathers, in ascending output order,
// weight * gy from the outputs that read it (both taps count where they coincide at the border).
// Deterministic, no atomics.
#include "index.glsl"
#include "resize.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 3) writeonly buffer GradX { float gx[]; };
void main() {
  uint i = linear_invocation();
  if (i >= pc.planes * pc.in_h * pc.in_w) return;
  uint iw = i % pc.in_w, ih = (i / pc.in_w) % pc.in_h, plane = i / (pc.in_w * pc.in_h);
  uvec2 rows = rows_reading(ih), cols = cols_reading(iw);
  float acc = 0.0;
  for (uint oh = rows.x; oh < rows.y; ++oh) {
    float fh = row_frac(oh);
    float wh = (row_lo(oh) == ih ? 1.0 - fh : 0.0) + (row_hi(oh) == ih ? fh : 0.0);
    uint row = (plane * pc.out_h + oh) * pc.out_w;
    float along = 0.0;
    for (uint ow = cols.x; ow < cols.y; ++ow) {
      float fw = col_frac(ow);
      float ww = (col_lo(ow) == iw ? 1.0 - fw : 0.0) + (col_hi(ow) == iw ? fw : 0.0);
      along += ww * gy[row + ow];
    }
    acc += wh * along;
  }
  gx[i] = acc;
}
