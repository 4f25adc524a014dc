#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/backward_input: see backward_input.glsl.
#define OPERAND_TEXELS 0
#include "backward_input.glsl"
