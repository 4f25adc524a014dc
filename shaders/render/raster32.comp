#version 450
#extension GL_GOOGLE_include_directive : require
// The fallback for devices without 64-bit atomics: keys are (id, depth bits) word pairs, filled in two passes.
layout(std430, binding = 2) buffer Keys { uint keys[]; };  // [images, H, W, 2]
#include "raster.glsl"
void test_pixel(uint pixel, float depth, uint id) {
  uint bits = floatBitsToUint(depth);
  if (PASS == 0) atomicMin(keys[2 * pixel + 1], bits);
  else if (keys[2 * pixel + 1] == bits) atomicMin(keys[2 * pixel], id);
}
