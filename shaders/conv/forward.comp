#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "conv/forward_texels" (cmake/shaders.cmake).
// Convolution forward, CPU profile (lavapipe): implicit GEMM in registers, no shared memory, no barrier.
// On lavapipe (Mesa 22) a buffer load inside any loop or branch becomes a loop over the SIMD lanes (~17
// instructions per lane), uniform address or not; only loads outside all control flow are scalar broadcasts. So
// the kernel minimizes load instructions per FMA:
// - a workgroup owns OT output channels of one group; each lane of a subgroup loads the weight of a different
//   channel and subgroupBroadcast hands it to all lanes (one load instead of one per channel);
// - each lane owns PT output rows of one output column (n, ow); per (c, kw) it loads the input rows those PT
//   rows and the KH taps touch once (the window WIN; rows no tap uses are never loaded) and reuses them.
// Works for any subgroup size SG: the local size is a multiple of every power of two up to 64, so subgroups are
// full.
// Grid: x (+ z fold) = blocks of 64 lanes over N x ceil(OH / PT) x OW, y = groups * channel_tiles.
#include "operands.glsl"
#include "activation.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const int OT = 32;
layout(constant_id = 1) const int PT = 8;
layout(constant_id = 2) const int KH = 3;
layout(constant_id = 3) const int SH = 1;  // stride_h
layout(constant_id = 4) const int DH = 1;  // dilation_h
layout(constant_id = 5) const bool HAS_BIAS = false;
layout(constant_id = 6) const int ACT = 0;
// The device's subgroup size (gl_SubgroupSize for these SPIR-V 1.5 pipelines) as a constant, so that the
// broadcast lane and register indices below resolve at compile time.
layout(constant_id = 7) const uint SG = 8;
const int OT_PER_LANE = int((OT + SG - 1) / SG);  // values of a OT-wide tile each lane loads
const int WIN = (PT - 1) * SH + (KH - 1) * DH + 1;
FLOAT_INPUT(0, X, x);
FLOAT_INPUT(1, Wt, w);
layout(std430, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, binding = 3) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

void main() {
  uint Cg = pc.s.C / pc.s.groups, Og = pc.s.O / pc.s.groups, HW = pc.s.H * pc.s.W;
  uint row_blocks = (pc.s.OH + PT - 1) / PT, columns = pc.s.N * row_blocks * pc.s.OW;
  uint group = gl_WorkGroupID.y / pc.s.channel_tiles;
  uint o0 = group * Og + (gl_WorkGroupID.y % pc.s.channel_tiles) * OT, o_end = (group + 1) * Og;
  uint q = (gl_WorkGroupID.x + gl_WorkGroupID.z * gl_NumWorkGroups.x) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
  bool live = q < columns;
  if (subgroupAll(!live)) return;  // whole spare subgroups; the rest keep every lane for the broadcasts
  q = min(q, columns - 1);        // spare lanes compute a copy of the last column and store nothing
  uint n = q / (row_blocks * pc.s.OW), oh0 = (q / pc.s.OW) % row_blocks * PT, ow = q % pc.s.OW;
  int ih0 = int(oh0 * SH) - pc.s.pad_h, iw0 = int(ow * pc.s.stride_w) - pc.s.pad_w;
  uint xbase = (n * pc.s.C + group * Cg) * HW;

  // Lane l of a subgroup loads the weights of channels o0 + l, o0 + l + SG, ... (clamped to the group: the sums
  // of channels past its end are never stored).
  uint lane = gl_SubgroupInvocationID;
  uint wrow[OT_PER_LANE];
  [[unroll]] for (int t = 0; t < OT_PER_LANE; ++t)
    wrow[t] = min(o0 + t * SG + lane, o_end - 1) * Cg * pc.s.KH * pc.s.KW;

  float acc[OT][PT];
  [[unroll]] for (int i = 0; i < OT; ++i)
    [[unroll]] for (int j = 0; j < PT; ++j) acc[i][j] = 0.0;

  for (uint kw = 0; kw < pc.s.KW; ++kw) {
    int iw = iw0 + int(kw * pc.s.dilation_w);
    bool col_inside = uint(iw) < pc.s.W;
    for (uint c = 0; c < Cg; ++c) {
      float win[WIN];
      [[unroll]] for (int r = 0; r < WIN; ++r) {
        int ih = ih0 + r;
        win[r] = 0.0;
        if (col_inside && uint(ih) < pc.s.H) win[r] = LOAD(x, xbase + c * HW + uint(ih) * pc.s.W + uint(iw));
      }
      float mine[KH][OT_PER_LANE];
      [[unroll]] for (int kh = 0; kh < KH; ++kh)
        [[unroll]] for (int t = 0; t < OT_PER_LANE; ++t) mine[kh][t] = LOAD(w, wrow[t] + (c * KH + kh) * pc.s.KW + kw);
      [[unroll]] for (int i = 0; i < OT; ++i) {
        [[unroll]] for (int kh = 0; kh < KH; ++kh) {
          float wv = subgroupBroadcast(mine[kh][i / SG], i % SG);
          [[unroll]] for (int j = 0; j < PT; ++j) acc[i][j] = fma(wv, win[j * SH + kh * DH], acc[i][j]);
        }
      }
    }
  }

  if (!live) return;
  uint P = pc.s.OH * pc.s.OW;
  [[unroll]] for (int i = 0; i < OT; ++i) {
    uint o = o0 + i;
    if (o >= o_end) break;
    float b = HAS_BIAS ? bias[o] : 0.0;
    [[unroll]] for (int j = 0; j < PT; ++j) {
      uint oh = oh0 + j;
      if (oh < pc.s.OH) y[(n * pc.s.O + o) * P + oh * pc.s.OW + ow] = activate(ACT, acc[i][j] + b, pc.s.alpha);
    }
  }
}
