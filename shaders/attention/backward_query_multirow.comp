#version 450
#extension GL_GOOGLE_include_directive : require
// Softmax attention backward for dQ, CPU profile (backward_query_multirow.glsl),
// q, k and v read from storage buffers.
#define OPERAND_TEXELS 0
#include "backward_query_multirow.glsl"
