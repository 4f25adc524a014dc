#version 450
#extension GL_GOOGLE_include_directive : require
// Deterministic value gradient, step 3, rows read as u64vec4 blocks of 8 floats.
#define ROW_BLOCKS_INT64
#include "backward_value_gather.glsl"
