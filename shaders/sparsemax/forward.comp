#version 450
#extension GL_GOOGLE_include_directive : require
// Sparsemax over rows of length `cols`: one invocation per row (CPU-profile kernel). Passes over the row:
// its max, the multisection bracket of tau, then Michelot steps that write p = max(x - tau, 0) as they go
// (usually one: the bracket is narrow enough that the support no longer changes).
#include "index.glsl"
#include "tau_search.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { float z[]; };
layout(std430, binding = 1) writeonly buffer Out { float p[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float m = z[base];
  for (uint c = 1; c < pc.cols; ++c) m = max(m, z[base + c]);

  TauBracket t = tau_bracket();
  for (int pass = 0; pass < SPARSEMAX_SECTION_PASSES; ++pass) {
    tau_pass_begin(t);
    for (uint c = 0; c < pc.cols; ++c) tau_pass_add(t, z[base + c] - m);
    tau_pass_end(t);
  }

  float tau = tau_start(t);
  float support = t.n_lo;
  for (uint iter = 0;; ++iter) {
    float f = 0.0, n = 0.0;
    for (uint c = 0; c < pc.cols; ++c) {
      float d = (z[base + c] - m) - tau;
      if (d > 0.0) {
        f += d;
        n += 1.0;
      }
      p[base + c] = max(d, 0.0);
    }
    // The support size bounds the steps; n == 0 only through rounding, where stepping would divide by zero.
    if (n == support || n == 0.0 || iter >= pc.cols) break;
    tau = sparsemax_michelot_step(tau, f, n);
    support = n;
  }
}
