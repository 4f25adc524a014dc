#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/backward_reduce: see backward_reduce.glsl.
#define OPERAND_TEXELS 0
#include "backward_reduce.glsl"
