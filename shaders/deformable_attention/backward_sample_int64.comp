#version 450
#extension GL_GOOGLE_include_directive : require
// Per-sample backward, deterministic form, rows read as u64vec4 blocks: see backward_sample.comp.
#define ROW_BLOCKS_INT64
#include "backward_sample.glsl"
