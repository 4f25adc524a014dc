#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_atomic_float : require
// Per-sample backward, atomic form, rows read as u64vec4 blocks: see backward_sample_atomic.comp.
#define ATOMIC_VALUE_GRAD
#define ROW_BLOCKS_INT64
#include "backward_sample.glsl"
