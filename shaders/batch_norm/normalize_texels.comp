#version 450
#extension GL_GOOGLE_include_directive : require
// batch_norm/normalize_texels: see normalize.glsl.
#define OPERAND_TEXELS 1
#include "normalize.glsl"
