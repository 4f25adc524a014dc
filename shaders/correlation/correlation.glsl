// Shared by the correlation kernels: the push block (CorrelationPush in correlation.cpp) and the displacement of
// channel k.
#ifndef VKPOSE_CORRELATION_GLSL
#define VKPOSE_CORRELATION_GLSL
layout(push_constant) uniform Push { uint items; uint channels; uint height; uint width; uint displacement; } pc;

// Displacement channels per item: (2d + 1)^2.
uint taps() { return (2u * pc.displacement + 1u) * (2u * pc.displacement + 1u); }

// Channel k's displacement (dx, dy): k = (dy + d) * (2d + 1) + (dx + d).
ivec2 displacement_of(uint k) {
  uint side = 2u * pc.displacement + 1u;
  return ivec2(int(k % side), int(k / side)) - int(pc.displacement);
}

bool inside(ivec2 p) { return p.x >= 0 && p.y >= 0 && p.x < int(pc.width) && p.y < int(pc.height); }
#endif
