#version 450
#extension GL_GOOGLE_include_directive : require
// Fused softmax attention forward, CPU profile (forward_multirow.glsl),
// q, k and v read as RGBA32F texel buffers.
#define OPERAND_TEXELS 1
#include "forward_multirow.glsl"
