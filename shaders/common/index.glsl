// Shared by every kernel: the linear invocation index of a 1-D dispatch folded into x and y (see grid_1d).
#ifndef VKPOSE_INDEX_GLSL
#define VKPOSE_INDEX_GLSL
uint linear_invocation() {
  return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
}
uint linear_workgroup() { return gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x; }
#endif
