// Multi-scale deformable attention forward, one invocation per (n, q, m) with its D output columns in
// registers: for each level and point, the attention-weighted bilinear sample of the head's value rows.
// Included by forward.comp and forward_int64.comp (see sampling.glsl).
#include "index.glsl"
#include "sampling.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Value { float value[]; };
layout(std430, binding = 0) readonly buffer ValueBlocks { ROW_BLOCK_TYPE value_blocks[]; };
layout(std430, binding = 1) readonly buffer Locations { vec2 locations[]; };
layout(std430, binding = 2) readonly buffer Weights { float weights[]; };
layout(std430, binding = 3) writeonly buffer Out { float result[]; };
DEFINE_ROW_OPS(value, value, value_blocks)

void main() {
  uint row = linear_invocation();  // (n, q, m)
  if (row >= pc.batch * pc.queries * pc.heads) return;
  uint m = row % pc.heads, n = row / (pc.heads * pc.queries);
  float acc[D];
  [[unroll]] for (uint d = 0; d < D; ++d) acc[d] = 0.0;
  for (uint l = 0; l < LEVELS; ++l) {
    uint H = pc.level_h[l], W = pc.level_w[l];
    uint level_row = (n * pc.spatial + pc.level_start[l]) * pc.heads + m;  // value row of position 0
    for (uint p = 0; p < POINTS; ++p) {
      uint i = row * SAMPLES + l * POINTS + p;
      Corners k = bilinear_corners(locations[i], H, W);
      float a = weights[i];
      [[unroll]] for (uint c = 0; c < 4; ++c)
        value_axpy(acc, a * k.weight[c], (level_row + k.position[c] * pc.heads) * D);
    }
  }
  [[unroll]] for (uint d = 0; d < D; ++d) result[row * D + d] = acc[d];
}
