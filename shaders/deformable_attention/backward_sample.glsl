// Body of the per-sample backward kernels (backward_sample*.comp; _int64: rows as u64vec4), one invocation
// per (n, q, m) with grad_out's row in registers. For each sample: the four corner dot products g . v_c give
// grad_weight = g . sample and grad_location = (W, H) a g . d sample / d(w, h). The value gradient is either
// scattered with float atomics (ATOMIC_VALUE_GRAD) or left for the deterministic gather: the sample's four
// coefficients a * weight_c and its top-left bucket cell (-1 when it samples nothing).
#include "index.glsl"
#include "sampling.glsl"
layout(constant_id = 3) const bool VALUE_GRAD = true;
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Value { float value[]; };
layout(std430, binding = 0) readonly buffer ValueBlocks { ROW_BLOCK_TYPE value_blocks[]; };
layout(std430, binding = 1) readonly buffer Locations { vec2 locations[]; };
layout(std430, binding = 2) readonly buffer Weights { float weights[]; };
layout(std430, binding = 3) readonly buffer GradOut { float grad_out[]; };
layout(std430, binding = 3) readonly buffer GradOutBlocks { ROW_BLOCK_TYPE grad_out_blocks[]; };
layout(std430, binding = 4) writeonly buffer GradLocations { vec2 grad_locations[]; };
layout(std430, binding = 5) writeonly buffer GradWeights { float grad_weights[]; };
#ifdef ATOMIC_VALUE_GRAD
layout(std430, binding = 6) buffer GradValue { float grad_value[]; };  // zeroed before
#else
layout(std430, binding = 6) writeonly buffer Cells { int cells[]; };          // [N, Q, M, L, P]
layout(std430, binding = 7) writeonly buffer Coefficients { vec4 coef[]; };  // [N, Q, M, L, P] x 4 corners
#endif
DEFINE_ROW_OPS(value, value, value_blocks)
DEFINE_ROW_OPS(grad_out, grad_out, grad_out_blocks)

void main() {
  uint row = linear_invocation();  // (n, q, m)
  if (row >= pc.batch * pc.queries * pc.heads) return;
  uint m = row % pc.heads, n = row / (pc.heads * pc.queries);
  float g[D];
  grad_out_load(g, row * D);
  for (uint l = 0; l < LEVELS; ++l) {
    uint H = pc.level_h[l], W = pc.level_w[l];
    uint level_row = (n * pc.spatial + pc.level_start[l]) * pc.heads + m;
    for (uint p = 0; p < POINTS; ++p) {
      uint i = row * SAMPLES + l * POINTS + p;
      Corners k = bilinear_corners(locations[i], H, W);
      float a = weights[i];
      float gv[4];  // g . v_c, 0 for a corner off the map
      [[unroll]] for (uint c = 0; c < 4; ++c) {
        float dot = value_dot(g, (level_row + k.position[c] * pc.heads) * D);
        gv[c] = k.valid[c] ? dot : 0.0;
      }
      float hh = 1.0 - k.lh, hw = 1.0 - k.lw;
      grad_weights[i] = k.weight[0] * gv[0] + k.weight[1] * gv[1] + k.weight[2] * gv[2] + k.weight[3] * gv[3];
      float d_w = hh * (gv[1] - gv[0]) + k.lh * (gv[3] - gv[2]);
      float d_h = hw * (gv[2] - gv[0]) + k.lw * (gv[3] - gv[1]);
      grad_locations[i] = k.inside ? vec2(float(W) * a * d_w, float(H) * a * d_h) : vec2(0.0);
      if (!VALUE_GRAD) continue;
#ifdef ATOMIC_VALUE_GRAD
      [[unroll]] for (uint c = 0; c < 4; ++c) {
        float s = a * k.weight[c];
        if (!k.valid[c] || s == 0.0) continue;
        uint base = (level_row + k.position[c] * pc.heads) * D;
        [[unroll]] for (uint d = 0; d < D; ++d) atomicAdd(grad_value[base + d], s * g[d]);
      }
#else
      cells[i] = k.inside ? int(corner_cell(k, W)) : -1;
      coef[i] = a * vec4(k.weight[0], k.weight[1], k.weight[2], k.weight[3]);
#endif
    }
  }
}
