#version 450
#extension GL_GOOGLE_include_directive : require
// Deformable attention forward, rows read as vec4 blocks (devices without shaderInt64).
#include "forward.glsl"
