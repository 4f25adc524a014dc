// Workgroup reductions for the GPU-profile sparsemax kernels: subgroup reductions, then one partial per
// subgroup in shared memory. Workgroups have at most 64 invocations (see sparsemax.cpp), so 64 partials per
// value hold any subgroup size, even 1. Every call ends with a barrier, so calls may follow one another.
#ifndef VKPOSE_SPARSEMAX_WORKGROUP_REDUCE_GLSL
#define VKPOSE_SPARSEMAX_WORKGROUP_REDUCE_GLSL
#define SPARSEMAX_MAX_SUBGROUPS 64
shared float partials[2 * SPARSEMAX_SECTIONS * SPARSEMAX_MAX_SUBGROUPS];  // [value][subgroup]
shared float totals[2 * SPARSEMAX_SECTIONS];

float workgroup_max(float v) {
  v = subgroupMax(v);
  if (subgroupElect()) partials[gl_SubgroupID] = v;
  barrier();
  float r = partials[0];
  for (uint s = 1; s < gl_NumSubgroups; ++s) r = max(r, partials[s]);
  barrier();
  return r;
}

vec2 workgroup_sum(vec2 v) {
  v = subgroupAdd(v);
  if (subgroupElect()) {
    partials[gl_SubgroupID] = v.x;
    partials[SPARSEMAX_MAX_SUBGROUPS + gl_SubgroupID] = v.y;
  }
  barrier();
  vec2 r = vec2(0.0);
  for (uint s = 0; s < gl_NumSubgroups; ++s) r += vec2(partials[s], partials[SPARSEMAX_MAX_SUBGROUPS + s]);
  barrier();
  return r;
}

// Sums every invocation's candidate accumulators, so that all invocations hold the row's totals.
void workgroup_sum_bracket(inout TauBracket t) {
  for (int c = 0; c < SPARSEMAX_SECTIONS; ++c) {
    float f = subgroupAdd(t.f[c]);
    float n = subgroupAdd(t.n[c]);
    if (subgroupElect()) {
      partials[c * SPARSEMAX_MAX_SUBGROUPS + gl_SubgroupID] = f;
      partials[(SPARSEMAX_SECTIONS + c) * SPARSEMAX_MAX_SUBGROUPS + gl_SubgroupID] = n;
    }
  }
  barrier();
  uint value = gl_LocalInvocationID.x;  // workgroups have at least 2 * SPARSEMAX_SECTIONS = 32 invocations
  if (value < 2 * SPARSEMAX_SECTIONS) {
    float s = 0.0;
    for (uint k = 0; k < gl_NumSubgroups; ++k) s += partials[value * SPARSEMAX_MAX_SUBGROUPS + k];
    totals[value] = s;
  }
  barrier();
  for (int c = 0; c < SPARSEMAX_SECTIONS; ++c) {
    t.f[c] = totals[c];
    t.n[c] = totals[SPARSEMAX_SECTIONS + c];
  }
  barrier();
}
#endif
