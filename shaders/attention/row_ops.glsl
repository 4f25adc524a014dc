// Row operations of the per-row (CPU-profile) attention kernels, after attention_common.glsl.
#ifndef VKPOSE_ATTENTION_ROW_OPS_GLSL
#define VKPOSE_ATTENTION_ROW_OPS_GLSL
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// The per-row kernels' fast path keeps whole rows in registers; wider heads take a general path that reads
// rows from memory and splits the output into CHUNK-column chunks.
const bool ROWS_FIT = D_FITS && DV_FITS;

// q, k and v again, as blocks of 8 floats.
layout(std430, binding = 0) readonly buffer Q8 { u64vec4 q8[]; };
layout(std430, binding = 1) readonly buffer K8 { u64vec4 k8[]; };
layout(std430, binding = 2) readonly buffer V8 { u64vec4 v8[]; };

// Float e (0..7) of a block of eight.
float block_float(u64vec4 w, uint e) {
  uvec2 pair = unpack32(w[e / 2]);
  return uintBitsToFloat(e % 2 == 0 ? pair.x : pair.y);
}

// For a row of WIDTH floats at buf[base] and a register row r of as many:
//   name_load(r, base): r = the row;  name_dot(r, base): r . row;  name_axpy(r, w, base): r += w row.
// On lavapipe a buffer load costs a loop over the SIMD lanes per component, and a 64-bit component carries
// two floats, so rows whose length is a multiple of 8 load as u64vec4 blocks (their bases are multiples of 8).
#define DEFINE_ROW_OPS(name, buf, buf8, WIDTH)                                               \
  void name##_load(out float r[WIDTH], uint base) {                                          \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        u64vec4 w8 = buf8[base / 8 + b8];                                                    \
        [[unroll]] for (uint e = 0; e < 8; ++e) r[b8 * 8 + e] = block_float(w8, e);          \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) r[c] = buf[base + c];                      \
    }                                                                                        \
  }                                                                                          \
  float name##_dot(float r[WIDTH], uint base) {                                              \
    float s = 0.0;                                                                           \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        u64vec4 w8 = buf8[base / 8 + b8];                                                    \
        [[unroll]] for (uint e = 0; e < 8; ++e) s += r[b8 * 8 + e] * block_float(w8, e);     \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) s += r[c] * buf[base + c];                 \
    }                                                                                        \
    return s;                                                                                \
  }                                                                                          \
  void name##_axpy(inout float r[WIDTH], float w, uint base) {                               \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        u64vec4 w8 = buf8[base / 8 + b8];                                                    \
        [[unroll]] for (uint e = 0; e < 8; ++e) r[b8 * 8 + e] += w * block_float(w8, e);     \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) r[c] += w * buf[base + c];                 \
    }                                                                                        \
  }
DEFINE_ROW_OPS(q, q, q8, D_REG)
DEFINE_ROW_OPS(k, k, k8, D_REG)
DEFINE_ROW_OPS(v, v, v8, DV_REG)
#endif
