#version 450
#extension GL_GOOGLE_include_directive : require
// Fused softmax attention forward, CPU profile (forward_multirow.glsl),
// q, k and v read from storage buffers.
#define OPERAND_TEXELS 0
#include "forward_multirow.glsl"
