#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/backward_reduce_texels: see backward_reduce.glsl.
#define OPERAND_TEXELS 1
#include "backward_reduce.glsl"
