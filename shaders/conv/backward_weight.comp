#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "conv/backward_weight_texels" (cmake/shaders.cmake).
// Convolution backward weight (grad of the weight), CPU profile:
//   dw[o, c, kh, kw] = sum_{n, oh, ow} dy[n, o, oh, ow] x[n, c, oh * stride_h - pad_h + kh * dil_h, ...].
// A workgroup owns OT output channels of one group (dy loaded one channel per lane and subgroupBroadcast, as the
// weights in forward.comp) and a chunk of output columns (n, ow); each lane owns PT (c, kw) pairs with all KH
// taps. Walking down a column, the KH input rows of a step are a window that slides by stride_h rows when
// dil_h = 1, so only the stride_h new rows are loaded per step (all KH otherwise).
// Writes one partial sum per chunk: partial[chunk, o, c, kh, kw] (the op sums the chunks).
// Grid: x = blocks of 64 lanes x PT over Cg * KW, y = groups * channel_tiles, z = chunks.
#include "operands.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const int OT = 16;
layout(constant_id = 1) const int PT = 4;
layout(constant_id = 2) const int KH = 3;
layout(constant_id = 3) const int SH = 1;  // stride_h
layout(constant_id = 4) const int DH = 1;  // dilation_h
// The device's subgroup size (gl_SubgroupSize for these SPIR-V 1.5 pipelines) as a constant, so that the
// broadcast lane and register indices below resolve at compile time.
layout(constant_id = 5) const uint SG = 8;
const int OT_PER_LANE = int((OT + SG - 1) / SG);  // values of a OT-wide tile each lane loads
const bool SLIDE = DH == 1 && SH < KH;
const int KEEP = SLIDE ? KH - SH : 0;  // window rows a step inherits from the previous one
FLOAT_INPUT(0, DY, dy);
FLOAT_INPUT(1, X, x);
layout(std430, binding = 2) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

void main() {
  uint Cg = pc.s.C / pc.s.groups, Og = pc.s.O / pc.s.groups, HW = pc.s.H * pc.s.W, P = pc.s.OH * pc.s.OW;
  uint pairs = Cg * pc.s.KW;
  uint group = gl_WorkGroupID.y / pc.s.channel_tiles;
  uint o0 = group * Og + (gl_WorkGroupID.y % pc.s.channel_tiles) * OT, o_end = (group + 1) * Og;
  uint q0 = gl_WorkGroupID.x * gl_WorkGroupSize.x * PT + gl_LocalInvocationID.x;
  // The output columns (n, ow) of this workgroup's chunk.
  uint col_begin = gl_WorkGroupID.z * pc.s.chunk;
  uint col_end = min(col_begin + pc.s.chunk, pc.s.N * pc.s.OW);
  if (subgroupAll(q0 >= pairs)) return;  // whole spare subgroups; the rest keep every lane for the broadcasts

  uint chan[PT];
  int kw_off[PT];
  [[unroll]] for (int j = 0; j < PT; ++j) {
    uint pair = min(q0 + j * gl_WorkGroupSize.x, pairs - 1);
    chan[j] = (group * Cg + pair / pc.s.KW) * HW;
    kw_off[j] = int((pair % pc.s.KW) * pc.s.dilation_w) - pc.s.pad_w;
  }
  uint lane = gl_SubgroupInvocationID;
  uint dy_chan[OT_PER_LANE];
  [[unroll]] for (int t = 0; t < OT_PER_LANE; ++t) dy_chan[t] = min(o0 + t * SG + lane, o_end - 1) * P;

  float acc[OT][PT][KH];
  [[unroll]] for (int i = 0; i < OT; ++i)
    [[unroll]] for (int j = 0; j < PT; ++j)
      [[unroll]] for (int kh = 0; kh < KH; ++kh) acc[i][j][kh] = 0.0;

  for (uint col = col_begin; col < col_end; ++col) {
    uint n = col / pc.s.OW, ow = col % pc.s.OW;
    uint xbase[PT];
    bool col_ok[PT];
    [[unroll]] for (int j = 0; j < PT; ++j) {
      int iw = int(ow * pc.s.stride_w) + kw_off[j];
      col_ok[j] = uint(iw) < pc.s.W;
      xbase[j] = n * pc.s.C * HW + chan[j] + uint(iw);
    }
    float win[PT][KH];
    // Prime the rows step 0 inherits, where the shift below expects them: row kh - pad_h at win[kh + SH].
    [[unroll]] for (int kh = 0; kh < KEEP; ++kh) {
      int ih = kh - pc.s.pad_h;
      [[unroll]] for (int j = 0; j < PT; ++j) {
        win[j][kh + SH] = 0.0;
        if (col_ok[j] && uint(ih) < pc.s.H) win[j][kh + SH] = LOAD(x, xbase[j] + uint(ih) * pc.s.W);
      }
    }
    uint dy_col = n * pc.s.O * P + ow;
    for (uint oh = 0; oh < pc.s.OH; ++oh) {
      int ih_top = int(oh * SH) - pc.s.pad_h;
      [[unroll]] for (int j = 0; j < PT; ++j) {
        [[unroll]] for (int kh = 0; kh < KEEP; ++kh) win[j][kh] = win[j][kh + SH];
        [[unroll]] for (int kh = KEEP; kh < KH; ++kh) {
          int ih = ih_top + kh * DH;
          win[j][kh] = 0.0;
          if (col_ok[j] && uint(ih) < pc.s.H) win[j][kh] = LOAD(x, xbase[j] + uint(ih) * pc.s.W);
        }
      }
      float mine[OT_PER_LANE];
      [[unroll]] for (int t = 0; t < OT_PER_LANE; ++t) mine[t] = LOAD(dy, dy_col + dy_chan[t] + oh * pc.s.OW);
      [[unroll]] for (int i = 0; i < OT; ++i) {
        float d = subgroupBroadcast(mine[i / SG], i % SG);
        [[unroll]] for (int j = 0; j < PT; ++j)
          [[unroll]] for (int kh = 0; kh < KH; ++kh) acc[i][j][kh] = fma(d, win[j][kh], acc[i][j][kh]);
      }
    }
  }

  uint KK = KH * pc.s.KW, out_base = gl_WorkGroupID.z * pc.s.O * Cg * KK;
  [[unroll]] for (int j = 0; j < PT; ++j) {
    uint pair = q0 + j * gl_WorkGroupSize.x;
    if (pair >= pairs) break;
    uint c = pair / pc.s.KW, kw = pair % pc.s.KW;
    [[unroll]] for (int i = 0; i < OT; ++i) {
      uint o = o0 + i;
      if (o >= o_end) break;
      [[unroll]] for (int kh = 0; kh < KH; ++kh)
        partial[out_base + ((o * Cg + c) * KH + kh) * pc.s.KW + kw] = acc[i][j][kh];
    }
  }
}
