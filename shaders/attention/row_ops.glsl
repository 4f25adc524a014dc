// Row operations of the per-row (CPU-profile) attention kernels, after attention_common.glsl.
#ifndef VKPOSE_ATTENTION_ROW_OPS_GLSL
#define VKPOSE_ATTENTION_ROW_OPS_GLSL
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// The per-row kernels' fast path keeps whole rows in registers; wider heads take a general path that reads
// rows from memory and splits the output into CHUNK-column chunks.
const bool ROWS_FIT = D_FITS && DV_FITS;

// Eight consecutive floats of a row, and float e (0..7) of them.
struct Floats8 {
  vec4 lo, hi;
};
float block_float(Floats8 w, uint e) { return e < 4 ? w.lo[e] : w.hi[e - 4]; }
Floats8 floats8(u64vec4 w) {
  return Floats8(vec4(uintBitsToFloat(unpack32(w.x)), uintBitsToFloat(unpack32(w.y))),
                 vec4(uintBitsToFloat(unpack32(w.z)), uintBitsToFloat(unpack32(w.w))));
}

// A float input read by rows: name_block(i) is its block i of 8 floats, name_at(i) its float i.
//   STORAGE_ROWS(name, binding): through a storage buffer, alongside the kernel's `float name[]` at that binding.
//     On lavapipe a buffer load costs a loop over the SIMD lanes per component, and a 64-bit component carries
//     two floats, so blocks load as u64vec4.
//   TEXEL_ROWS(name, binding): through an RGBA32F texel buffer (the OPERAND_TEXELS variants), whose fetches
//     llvmpipe's texture path makes without that loop.
#define STORAGE_ROWS(name, binding_)                                                               \
  layout(std430, binding = binding_) readonly buffer name##_Blocks { u64vec4 name##_blocks[]; };   \
  Floats8 name##_block(uint i) { return floats8(name##_blocks[i]); }                               \
  float name##_at(uint i) { return name[i]; }
#define TEXEL_ROWS(name, binding_)                                                                 \
  layout(binding = binding_) uniform samplerBuffer name##_texels;                                  \
  Floats8 name##_block(uint i) {                                                                   \
    return Floats8(texelFetch(name##_texels, int(2 * i)), texelFetch(name##_texels, int(2 * i + 1))); \
  }                                                                                                \
  float name##_at(uint i) { return texelFetch(name##_texels, int(i / 4))[i % 4]; }
#if OPERAND_TEXELS
TEXEL_ROWS(q, 0)
TEXEL_ROWS(k, 1)
TEXEL_ROWS(v, 2)
#else
STORAGE_ROWS(q, 0)
STORAGE_ROWS(k, 1)
STORAGE_ROWS(v, 2)
#endif

// For a row of WIDTH floats at element `base` of input `name` and a register row r of as many:
//   name_load(r, base): r = the row;  name_dot(r, base): r . row;  name_axpy(r, w, base): r += w row.
// Rows whose length is a multiple of 8 read blocks (their bases are multiples of 8).
#define DEFINE_ROW_OPS(name, WIDTH)                                                          \
  void name##_load(out float r[WIDTH], uint base) {                                          \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        Floats8 w8 = name##_block(base / 8 + b8);                                            \
        [[unroll]] for (uint e = 0; e < 8; ++e) r[b8 * 8 + e] = block_float(w8, e);          \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) r[c] = name##_at(base + c);                \
    }                                                                                        \
  }                                                                                          \
  float name##_dot(float r[WIDTH], uint base) {                                              \
    float s = 0.0;                                                                           \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        Floats8 w8 = name##_block(base / 8 + b8);                                            \
        [[unroll]] for (uint e = 0; e < 8; ++e) s += r[b8 * 8 + e] * block_float(w8, e);     \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) s += r[c] * name##_at(base + c);           \
    }                                                                                        \
    return s;                                                                                \
  }                                                                                          \
  void name##_axpy(inout float r[WIDTH], float w, uint base) {                               \
    if (WIDTH % 8 == 0) {                                                                    \
      [[unroll]] for (uint b8 = 0; b8 < WIDTH / 8; ++b8) {                                   \
        Floats8 w8 = name##_block(base / 8 + b8);                                            \
        [[unroll]] for (uint e = 0; e < 8; ++e) r[b8 * 8 + e] += w * block_float(w8, e);     \
      }                                                                                      \
    } else {                                                                                 \
      [[unroll]] for (uint c = 0; c < WIDTH; ++c) r[c] += w * name##_at(base + c);           \
    }                                                                                        \
  }
DEFINE_ROW_OPS(q, D_REG)
DEFINE_ROW_OPS(k, D_REG)
DEFINE_ROW_OPS(v, DV_REG)
#endif
