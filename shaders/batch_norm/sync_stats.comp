#version 450
#extension GL_GOOGLE_include_directive : require
// SyncBatchNorm: the statistics of the global batch from each rank's own (mean, 1/sqrt(var + eps)), in three
// phases around two averages across the ranks (Graph::average_across_ranks; the ranks hold equal shares). The
// variance combines as var = mean over ranks of (var_r + (mean_r - mean)^2), which keeps it free of the
// cancellation of E[x^2] - mean^2.
//   PHASE 0: global_mean := mean_r, var := var_r                        (then global_mean is averaged)
//   PHASE 1: var := var_r + (mean_r - global_mean)^2                     (then var is averaged)
//   PHASE 2: mean := global_mean, rstd := 1 / sqrt(var + eps), and the running statistics updated as PyTorch
//            does, running = (1 - momentum) running + momentum batch, with the unbiased variance of `count` values.
#include "index.glsl"
layout(constant_id = 0) const uint PHASE = 0;
layout(local_size_x = 64) in;
layout(std430, binding = 0) buffer Mean { float mean[]; };
layout(std430, binding = 1) buffer Rstd { float rstd[]; };
layout(std430, binding = 2) buffer GlobalMean { float global_mean[]; };
layout(std430, binding = 3) buffer Var { float var[]; };
layout(std430, binding = 4) buffer RunningMean { float running_mean[]; };
layout(std430, binding = 5) buffer RunningVar { float running_var[]; };
layout(push_constant) uniform Push { uint c; float eps; float momentum; float count; } pc;
void main() {
  uint ch = linear_invocation();
  if (ch >= pc.c) return;
  if (PHASE == 0) {
    float r = rstd[ch];
    global_mean[ch] = mean[ch];
    var[ch] = max(1.0 / (r * r) - pc.eps, 0.0);
  } else if (PHASE == 1) {
    float d = mean[ch] - global_mean[ch];
    var[ch] += d * d;
  } else {
    float mu = global_mean[ch], v = var[ch];
    mean[ch] = mu;
    rstd[ch] = inversesqrt(v + pc.eps);
    running_mean[ch] = (1.0 - pc.momentum) * running_mean[ch] + pc.momentum * mu;
    running_var[ch] = (1.0 - pc.momentum) * running_var[ch] + pc.momentum * v * (pc.count / (pc.count - 1.0));
  }
}
