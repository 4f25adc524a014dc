#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// C = act(op(A) op(B) + bias + residual) on CPU devices, A and B read as RGBA32F texels (see regtile.glsl).
#define OPERAND_TEXELS 1
#include "regtile.glsl"
