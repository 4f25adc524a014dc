#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/normalize: see normalize.glsl.
#define OPERAND_TEXELS 0
#include "normalize.glsl"
