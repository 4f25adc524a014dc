#version 450
#extension GL_GOOGLE_include_directive : require
// Softmax attention backward for dK and dV, CPU profile (backward_key_multirow.glsl),
// q, k and v read from storage buffers.
#define OPERAND_TEXELS 0
#include "backward_key_multirow.glsl"
