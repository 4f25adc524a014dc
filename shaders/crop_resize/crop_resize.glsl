// Shared by the crop-resize kernels: the push block (CropResizePush in crop_resize.cpp) and the sampling position,
// computed by one `precise` expression so that the backward finds exactly the taps the forward read.
#ifndef VKPOSE_CROP_RESIZE_GLSL
#define VKPOSE_CROP_RESIZE_GLSL
layout(push_constant) uniform Push { uint items; uint channels; uint in_h; uint in_w; uint out_h; uint out_w; } pc;
layout(std430, binding = 1) readonly buffer Crops { vec4 crops[]; };  // [N, 4] x0 y0 width height

// Output index o of `count` along an axis whose window starts at `start` with `size` pixels: the sample position
// in image pixels (pixel centres at integers).
float sample_position(float start, float size, uint o, uint count) {
  precise float step = size / float(count);
  precise float p = start - 0.5 + (float(o) + 0.5) * step;
  return p;
}

// The weight with which a sample at `p` reads pixel `i` (bilinear: taps floor(p) and floor(p) + 1).
float tap_weight(float p, int i) {
  float lo = floor(p);
  precise float frac = p - lo;
  int l = int(lo);
  return (l == i ? 1.0 - frac : 0.0) + (l + 1 == i ? frac : 0.0);
}
#endif
