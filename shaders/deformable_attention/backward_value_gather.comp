#version 450
#extension GL_GOOGLE_include_directive : require
// Deterministic value gradient, step 3, rows read as vec4 blocks (devices without shaderInt64).
#include "backward_value_gather.glsl"
