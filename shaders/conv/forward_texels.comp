#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_control_flow_attributes : require
// conv/forward_texels: see forward.glsl.
#define OPERAND_TEXELS 1
#include "forward.glsl"
