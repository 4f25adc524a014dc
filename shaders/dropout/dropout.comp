#version 450
#extension GL_GOOGLE_include_directive : require
// y[i] = keep(i) ? x[i] * scale : 0, where keep(i) is a hash of (seed, step counter, salt, i) compared with a
// threshold. Nothing is stored: the backward runs this same kernel on the output gradient and so recomputes the
// identical mask. The step counter is read from a buffer the host refreshes before every replay, so a recorded
// command buffer draws a new mask each run.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) readonly buffer Step { uint step_counter; };
layout(std430, binding = 2) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push {
  uint count;
  uint seed_lo;
  uint seed_hi;
  uint salt;       // tells apart the dropout ops of one graph
  uint threshold;  // drop when hash < threshold = p * 2^32
  float scale;     // 1 / (1 - p)
} pc;

// PCG-RXS-M-XS hash (Jarzynski & Olano, "Hash Functions for GPU Rendering", 2020): a bijection on 32 bits.
uint pcg_hash(uint v) {
  uint state = v * 747796405u + 2891336453u;
  uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
  return (word >> 22u) ^ word;
}

void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint key = pcg_hash(pc.seed_lo ^ pcg_hash(pc.seed_hi ^ pcg_hash(pc.salt ^ pcg_hash(step_counter))));
  bool keep = pcg_hash(key ^ pcg_hash(i)) >= pc.threshold;
  y[i] = keep ? x[i] * pc.scale : 0.0;
}
