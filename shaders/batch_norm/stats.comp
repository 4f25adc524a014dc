#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/stats: see stats.glsl.
#define OPERAND_TEXELS 0
#include "stats.glsl"
