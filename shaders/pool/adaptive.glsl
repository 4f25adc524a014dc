// Shared by adaptive average pooling and its backward: the push constants (PlanePush in pool.cpp) and PyTorch's
// windows, [floor(o * in / out), ceil((o + 1) * in / out)) along each axis.
#ifndef VKPOSE_POOL_ADAPTIVE_GLSL
#define VKPOSE_POOL_ADAPTIVE_GLSL
layout(push_constant) uniform Push { uint planes; uint in_h; uint in_w; uint out_h; uint out_w; } pc;
uvec2 adaptive_window(uint o, uint in_size, uint out_size) {
  return uvec2(o * in_size / out_size, ((o + 1) * in_size + out_size - 1) / out_size);
}
#endif
