#version 450
#extension GL_GOOGLE_include_directive : require
// Crop-resize forward, one invocation per output element: bilinear over the item's window, zeros outside.
#include "index.glsl"
#include "crop_resize.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer Image { float image[]; };
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
void main() {
  uint o = linear_invocation();
  if (o >= pc.items * pc.channels * pc.out_h * pc.out_w) return;
  uint ox = o % pc.out_w, oy = (o / pc.out_w) % pc.out_h, plane = o / (pc.out_w * pc.out_h);
  vec4 c = crops[plane / pc.channels];
  float px = sample_position(c.x, c.z, ox, pc.out_w), py = sample_position(c.y, c.w, oy, pc.out_h);
  float fx0 = floor(px), fy0 = floor(py);
  precise float ax = px - fx0, ay = py - fy0;
  int x0 = int(fx0), y0 = int(fy0), x1 = x0 + 1, y1 = y0 + 1;
  // Out-of-image taps weigh 0; their (clamped) loads stay in bounds.
  float vx0 = (x0 >= 0 && x0 < int(pc.in_w)) ? 1.0 : 0.0, vx1 = (x1 >= 0 && x1 < int(pc.in_w)) ? 1.0 : 0.0;
  float vy0 = (y0 >= 0 && y0 < int(pc.in_h)) ? 1.0 : 0.0, vy1 = (y1 >= 0 && y1 < int(pc.in_h)) ? 1.0 : 0.0;
  uint cx0 = uint(clamp(x0, 0, int(pc.in_w) - 1)), cx1 = uint(clamp(x1, 0, int(pc.in_w) - 1));
  uint cy0 = uint(clamp(y0, 0, int(pc.in_h) - 1)), cy1 = uint(clamp(y1, 0, int(pc.in_h) - 1));
  uint base = plane * pc.in_h * pc.in_w;
  float top = (1.0 - ax) * vx0 * image[base + cy0 * pc.in_w + cx0] + ax * vx1 * image[base + cy0 * pc.in_w + cx1];
  float bottom = (1.0 - ax) * vx0 * image[base + cy1 * pc.in_w + cx0] + ax * vx1 * image[base + cy1 * pc.in_w + cx1];
  y[o] = (1.0 - ay) * vy0 * top + ay * vy1 * bottom;
}
