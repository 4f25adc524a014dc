#version 450
#extension GL_GOOGLE_include_directive : require
// Deformable attention forward, rows read as u64vec4 blocks of 8 floats.
#define ROW_BLOCKS_INT64
#include "forward.glsl"
