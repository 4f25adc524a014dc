#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of adaptive average pooling, one invocation per input element: it gathers gy / window size from the
// outputs whose window holds it, in ascending output order. Those are o in [floor(i out / in),
// ceil((i + 1) out / in)); each is still checked against its window. Deterministic, no atomics.
#include "index.glsl"
#include "adaptive.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) writeonly buffer GradX { float gx[]; };
uvec2 covering_outputs(uint i, uint in_size, uint out_size) {
  return uvec2(i * out_size / in_size, min(((i + 1) * out_size + in_size - 1) / in_size, out_size));
}
bool inside(uint i, uvec2 window) { return i >= window.x && i < window.y; }
void main() {
  uint i = linear_invocation();
  if (i >= pc.planes * pc.in_h * pc.in_w) return;
  uint iw = i % pc.in_w, ih = (i / pc.in_w) % pc.in_h, plane = i / (pc.in_w * pc.in_h);
  uvec2 out_rows = covering_outputs(ih, pc.in_h, pc.out_h), out_cols = covering_outputs(iw, pc.in_w, pc.out_w);
  float acc = 0.0;
  for (uint oh = out_rows.x; oh < out_rows.y; ++oh) {
    uvec2 rows = adaptive_window(oh, pc.in_h, pc.out_h);
    if (!inside(ih, rows)) continue;
    for (uint ow = out_cols.x; ow < out_cols.y; ++ow) {
      uvec2 cols = adaptive_window(ow, pc.in_w, pc.out_w);
      if (inside(iw, cols))
        acc += gy[(plane * pc.out_h + oh) * pc.out_w + ow] / float((rows.y - rows.x) * (cols.y - cols.x));
    }
  }
  gx[i] = acc;
}
