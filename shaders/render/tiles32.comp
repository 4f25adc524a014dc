#version 450
#extension GL_GOOGLE_include_directive : require
// Large triangles, two-pass 32-bit depth test (see raster32.comp).
layout(std430, binding = 3) buffer Keys { uint keys[]; };
#include "tiles.glsl"
void test_pixel(uint pixel, float depth, uint id) {
  uint bits = floatBitsToUint(depth);
  if (PASS == 0) atomicMin(keys[2 * pixel + 1], bits);
  else if (keys[2 * pixel + 1] == bits) atomicMin(keys[2 * pixel], id);
}
