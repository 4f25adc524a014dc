#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_atomic_float : require
// Per-sample backward, atomic form: grad_weights, grad_locations, and float32 atomic adds into grad_value.
// Rows read as vec4 blocks (devices without shaderInt64; backward_sample_atomic_int64.comp otherwise).
#define ATOMIC_VALUE_GRAD
#include "backward_sample.glsl"
