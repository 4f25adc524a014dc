#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/stats_texels: see stats.glsl.
#define OPERAND_TEXELS 1
#include "stats.glsl"
