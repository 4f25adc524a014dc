#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_control_flow_attributes : require
// conv/backward_weight: see backward_weight.glsl.
#define OPERAND_TEXELS 0
#include "backward_weight.glsl"
