#version 450
#extension GL_GOOGLE_include_directive : require
// Second pass of the global gradient norm, one workgroup: norm = sqrt(sum of the partial sums) and the clip
// factor min(1, max_norm / (norm + 1e-6)) that the optimizer kernels multiply every gradient by
// (torch.nn.utils.clip_grad_norm_).
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer Partial { float partial[]; };
layout(std430, binding = 1) writeonly buffer Norm { float norm[]; };
layout(std430, binding = 2) writeonly buffer Factor { float factor[]; };
layout(push_constant) uniform Push { uint count; float max_norm; } pc;
shared float sums[256];
void main() {
  uint lane = gl_LocalInvocationID.x;
  float acc = 0.0;
  for (uint i = lane; i < pc.count; i += 256u) acc += partial[i];
  sums[lane] = acc;
  barrier();
  for (uint s = 128; s > 0; s >>= 1) {
    if (lane < s) sums[lane] += sums[lane + s];
    barrier();
  }
  if (lane == 0) {
    float n = sqrt(sums[0]);
    norm[0] = n;
    factor[0] = min(1.0, pc.max_norm / (n + 1e-6));
  }
}
