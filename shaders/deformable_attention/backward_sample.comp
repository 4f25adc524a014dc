#version 450
#extension GL_GOOGLE_include_directive : require
// Per-sample backward, deterministic form: grad_weights, grad_locations, and each sample's corner
// coefficients and bucket cell for bucket_build.comp and backward_value_gather.comp. Rows read as vec4 blocks
// (devices without shaderInt64; backward_sample_int64.comp otherwise).
#include "backward_sample.glsl"
