// Shared by every kernel: the linear invocation index of a 1-D dispatch folded into x and y (see grid_1d).
//
// A macro, not a function: gl_WorkGroupSize takes its value where it is used, and a function defined here
// (before the kernel's `layout(local_size_x = ...) in;`) would see the default size 1, so that every
// invocation of a second grid row past the first gl_NumWorkGroups.x would compute an index of the first row.
#ifndef VKPOSE_INDEX_GLSL
#define VKPOSE_INDEX_GLSL
#define linear_invocation() \
  (gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x)
uint linear_workgroup() { return gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x; }
#endif
