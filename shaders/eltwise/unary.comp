#version 450
#extension GL_GOOGLE_include_directive : require
// out = act(x) (ACT from activation.glsl), or out = alpha * x + beta for ACT = -1 (scale).
#include "index.glsl"
#include "activation.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; float alpha; float beta; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  y[i] = ACT < 0 ? pc.alpha * x[i] + pc.beta : activate(ACT, x[i], pc.alpha);
}
