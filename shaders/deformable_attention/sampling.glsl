// Shared by the deformable attention kernels: specialization and push constants, the bilinear corners of one
// sampling location, and value-row operations. Layouts: value [N, S, M, D]; sampling locations
// [N, Q, M, L, P, 2] (x, y in [0, 1]); attention weights [N, Q, M, L, P]; output [N, Q, M, D].
#ifndef VKPOSE_DEFORM_SAMPLING_GLSL
#define VKPOSE_DEFORM_SAMPLING_GLSL
#extension GL_EXT_control_flow_attributes : require

layout(constant_id = 0) const uint D = 1;       // head dimension
layout(constant_id = 1) const uint LEVELS = 1;  // L
layout(constant_id = 2) const uint POINTS = 1;  // P
const uint SAMPLES = LEVELS * POINTS;           // per (n, q, m)
const uint MAX_LEVELS = 8;

layout(push_constant) uniform Push {
  uint batch, queries, spatial, heads;  // N, Q, S, M
  uint cells;                           // sum_l (H_l + 1)(W_l + 1): bucket cells per (n, m)
  uint level_h[MAX_LEVELS];
  uint level_w[MAX_LEVELS];
  uint level_start[MAX_LEVELS];
} pc;

// Corner c of a sample: c = 0 (h0, w0), 1 (h0, w0 + 1), 2 (h0 + 1, w0), 3 (h0 + 1, w0 + 1), h0 = floor(h).
struct Corners {
  bool inside;       // -1 < h < H and -1 < w < W; otherwise the sample is 0 and has no gradient
  int h0, w0;        // top-left corner, in [-1, H - 1] x [-1, W - 1] when inside
  float lh, lw;      // h - h0, w - w0
  bool valid[4];     // the corner lies on the map (and the sample is inside)
  float weight[4];   // bilinear weight, 0 for a corner that is not valid
  uint position[4];  // the corner's row-major position in the level, clamped onto the map
};

Corners bilinear_corners(vec2 loc, uint H, uint W) {
  Corners k;
  float h = loc.y * float(H) - 0.5, w = loc.x * float(W) - 0.5;
  k.inside = h > -1.0 && w > -1.0 && h < float(H) && w < float(W);  // false for NaN
  h = k.inside ? h : 0.0;
  w = k.inside ? w : 0.0;
  float hf = floor(h), wf = floor(w);
  k.h0 = int(hf);
  k.w0 = int(wf);
  k.lh = h - hf;
  k.lw = w - wf;
  float hh = 1.0 - k.lh, hw = 1.0 - k.lw;
  bool top = k.inside && k.h0 >= 0, bottom = k.inside && k.h0 + 1 < int(H);
  bool left = k.w0 >= 0, right = k.w0 + 1 < int(W);
  k.valid[0] = top && left;
  k.valid[1] = top && right;
  k.valid[2] = bottom && left;
  k.valid[3] = bottom && right;
  float bilinear[4] = float[4](hh * hw, hh * k.lw, k.lh * hw, k.lh * k.lw);
  uint r0 = uint(clamp(k.h0, 0, int(H) - 1)), r1 = uint(clamp(k.h0 + 1, 0, int(H) - 1));
  uint c0 = uint(clamp(k.w0, 0, int(W) - 1)), c1 = uint(clamp(k.w0 + 1, 0, int(W) - 1));
  k.position[0] = r0 * W + c0;
  k.position[1] = r0 * W + c1;
  k.position[2] = r1 * W + c0;
  k.position[3] = r1 * W + c1;
  [[unroll]] for (uint c = 0; c < 4; ++c) k.weight[c] = k.valid[c] ? bilinear[c] : 0.0;
  return k;
}

// The bucket cell of a sample: its top-left corner (h0 + 1, w0 + 1) on a (H + 1) x (W + 1) grid.
uint corner_cell(Corners k, uint W) { return uint(k.h0 + 1) * (W + 1) + uint(k.w0 + 1); }

// Offset of level l's first cell among the pc.cells cells of one (n, m).
uint level_cell_base(uint l) {
  uint base = 0;
  [[unroll]] for (uint k = 0; k < LEVELS; ++k)
    if (k < l) base += (pc.level_h[k] + 1) * (pc.level_w[k] + 1);
  return base;
}

// Rows of D floats (value rows, grad_out rows) are read in blocks: lavapipe pays a loop over the SIMD lanes per
// loaded component, whatever its width, so the kernels' _int64 variants read u64vec4 blocks of 8 floats (about
// 1.5x faster on lavapipe than vec4 blocks of 4); the plain variants, for devices without shaderInt64, read
// vec4. A D that is not a multiple of the block reads floats one by one.
#ifdef ROW_BLOCKS_INT64
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#define ROW_BLOCK_TYPE u64vec4
const uint ROW_BLOCK = 8;
float block_float(u64vec4 w, uint e) {
  uvec2 pair = unpack32(w[e / 2]);
  return uintBitsToFloat(e % 2 == 0 ? pair.x : pair.y);
}
#else
#define ROW_BLOCK_TYPE vec4
const uint ROW_BLOCK = 4;
float block_float(vec4 w, uint e) { return w[e]; }
#endif

// name_dot(r, base) = r . row, name_axpy(r, a, base): r += a row, name_load(r, base): r = row, for the row at
// float offset `base` (a multiple of D) of the buffer seen as ROW_BUFFER (float[]) and BLOCKS (ROW_BLOCK_TYPE[]).
#define DEFINE_ROW_OPS(name, ROW_BUFFER, BLOCKS)                                                 \
  float name##_dot(float r[D], uint base) {                                                     \
    float s = 0.0;                                                                              \
    if (D % ROW_BLOCK == 0) {                                                                   \
      [[unroll]] for (uint b = 0; b < D / ROW_BLOCK; ++b) {                                     \
        ROW_BLOCK_TYPE v = BLOCKS[base / ROW_BLOCK + b];                                        \
        [[unroll]] for (uint e = 0; e < ROW_BLOCK; ++e) s += r[b * ROW_BLOCK + e] * block_float(v, e); \
      }                                                                                         \
    } else {                                                                                    \
      [[unroll]] for (uint d = 0; d < D; ++d) s += r[d] * ROW_BUFFER[base + d];                 \
    }                                                                                           \
    return s;                                                                                   \
  }                                                                                             \
  void name##_axpy(inout float r[D], float a, uint base) {                                      \
    if (D % ROW_BLOCK == 0) {                                                                   \
      [[unroll]] for (uint b = 0; b < D / ROW_BLOCK; ++b) {                                     \
        ROW_BLOCK_TYPE v = BLOCKS[base / ROW_BLOCK + b];                                        \
        [[unroll]] for (uint e = 0; e < ROW_BLOCK; ++e) r[b * ROW_BLOCK + e] += a * block_float(v, e); \
      }                                                                                         \
    } else {                                                                                    \
      [[unroll]] for (uint d = 0; d < D; ++d) r[d] += a * ROW_BUFFER[base + d];                 \
    }                                                                                           \
  }                                                                                             \
  void name##_load(out float r[D], uint base) {                                                 \
    [[unroll]] for (uint d = 0; d < D; ++d) r[d] = 0.0;                                         \
    name##_axpy(r, 1.0, base);                                                                  \
  }
#endif
