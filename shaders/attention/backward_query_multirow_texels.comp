#version 450
#extension GL_GOOGLE_include_directive : require
// Softmax attention backward for dQ, CPU profile (backward_query_multirow.glsl),
// q, k and v read as RGBA32F texel buffers.
#define OPERAND_TEXELS 1
#include "backward_query_multirow.glsl"
