#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of average pooling, one invocation per input element: it gathers gy / divisor from every output
// whose window covers it, in ascending output order. Deterministic, no atomics.
#include "index.glsl"
#include "window.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool COUNT_INCLUDE_PAD = true;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) writeonly buffer GradX { float gx[]; };
void main() {
  uint i = linear_invocation();
  if (i >= pc.planes * pc.in_h * pc.in_w) return;
  uint iw = i % pc.in_w, ih = (i / pc.in_w) % pc.in_h, plane = i / (pc.in_w * pc.in_h);
  uvec2 rows = covering_outputs(ih, pc.kernel_h, pc.stride_h, pc.pad_h, 1, pc.out_h);
  uvec2 cols = covering_outputs(iw, pc.kernel_w, pc.stride_w, pc.pad_w, 1, pc.out_w);
  float acc = 0.0;
  for (uint oh = rows.x; oh < rows.y; ++oh) {
    uint row = (plane * pc.out_h + oh) * pc.out_w;
    for (uint ow = cols.x; ow < cols.y; ++ow) acc += gy[row + ow] / avg_window(oh, ow, COUNT_INCLUDE_PAD).divisor;
  }
  gx[i] = acc;
}
