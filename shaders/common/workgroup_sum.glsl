// Workgroup-wide sum of a vec2 for the GPU-profile row and channel kernels (layer norm, batch norm): subgroup
// sums, then one partial per subgroup in shared memory; every invocation gets the total. Makes no assumption
// about the subgroup size. Call it at most once per kernel, from uniform control flow (the partials are not
// guarded for reuse).
#ifndef VKPOSE_WORKGROUP_SUM_GLSL
#define VKPOSE_WORKGROUP_SUM_GLSL
shared vec2 workgroup_partial[256];
vec2 workgroup_sum(vec2 v) {
  v = subgroupAdd(v);
  if (subgroupElect()) workgroup_partial[gl_SubgroupID] = v;
  barrier();
  vec2 total = vec2(0.0);
  for (uint k = 0; k < gl_NumSubgroups; ++k) total += workgroup_partial[k];
  return total;
}
#endif
