#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "conv/backward_data_texels" (cmake/shaders.cmake).
// Convolution backward data (grad of the input) for strides > 1, CPU profile (stride 1 runs as the forward
// kernel over dy with the flipped weight):
//   dx[n, c, ih, iw] = sum_{o, kh, kw} dy[n, o, oh, ow] w[o, c, kh, kw],  ih = oh * stride_h - pad_h + kh * dil_h.
// Decomposed by phase (ih mod stride_h, iw mod stride_w): a workgroup handles one phase, for which the taps that
// land on the stride grid are the same for every pixel, so it loops over those taps only (uniform bounds, no
// FMAs on zeros). Within a phase a workgroup owns CT input channels of one group (weights loaded one channel per
// lane and subgroupBroadcast, as in forward.comp); each lane owns PT input rows of the phase at one column.
// Grid: x (+ z fold) = blocks of 64 lanes over the columns of the largest phase, y = phases * groups * tiles.
#include "operands.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const int CT = 16;
layout(constant_id = 1) const int PT = 4;
// The device's subgroup size (gl_SubgroupSize for these SPIR-V 1.5 pipelines) as a constant, so that the
// broadcast lane and register indices below resolve at compile time.
layout(constant_id = 2) const uint SG = 8;
const int CT_PER_LANE = int((CT + SG - 1) / SG);  // values of a CT-wide tile each lane loads
FLOAT_INPUT(0, DY, dy);
FLOAT_INPUT(1, Wt, w);
layout(std430, binding = 2) writeonly buffer DX { float dx[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

// The taps k = first, first + step, ... < K for which phase + pad - k * dilation is a multiple of the stride
// (first = K when there is none). GLSL leaves % and / of negative integers undefined, so offsets are taken
// relative to bias = stride * K * dilation, which keeps them non-negative.
void phase_taps(uint phase, int pad, uint dilation, uint stride, uint K, out uint first, out uint step) {
  uint g = stride, d = dilation % stride;  // step = stride / gcd(stride, dilation)
  while (d != 0) {
    uint t = g % d;
    g = d;
    d = t;
  }
  step = stride / g;
  first = K;
  uint bias = stride * K * dilation;
  for (uint k = min(step, K); k-- > 0;)
    if ((phase + uint(pad) + bias - k * dilation) % stride == 0) first = k;
}

// (phase + pad - k * dilation) / stride for a tap phase_taps returned: an exact quotient, possibly negative.
int tap_offset(uint phase, int pad, uint dilation, uint stride, uint K, uint k) {
  uint bias = stride * K * dilation;
  return int((phase + uint(pad) + bias - k * dilation) / stride) - int(K * dilation);
}

void main() {
  uint Cg = pc.s.C / pc.s.groups, Og = pc.s.O / pc.s.groups, KK = pc.s.KH * pc.s.KW, P = pc.s.OH * pc.s.OW;
  uint tiles = pc.s.channel_tiles, phase = gl_WorkGroupID.y / (pc.s.groups * tiles);
  uint group = gl_WorkGroupID.y / tiles % pc.s.groups;
  uint c0 = gl_WorkGroupID.y % tiles * CT;  // within the group
  uint a = phase / pc.s.stride_w, b = phase % pc.s.stride_w;  // ih = a + stride_h * i, iw = b + stride_w * j
  uint rows = a < pc.s.H ? (pc.s.H - a + pc.s.stride_h - 1) / pc.s.stride_h : 0;  // H < stride leaves phases empty
  uint cols = b < pc.s.W ? (pc.s.W - b + pc.s.stride_w - 1) / pc.s.stride_w : 0;
  uint row_blocks = (rows + PT - 1) / PT, columns = pc.s.N * row_blocks * cols;
  uint q = (gl_WorkGroupID.x + gl_WorkGroupID.z * gl_NumWorkGroups.x) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
  bool live = q < columns;
  if (subgroupAll(!live)) return;  // whole spare subgroups; the rest keep every lane for the broadcasts
  q = min(q, columns - 1);        // spare lanes compute a copy of the last column and store nothing
  uint n = q / (row_blocks * cols), i0 = (q / cols) % row_blocks * PT, j = q % cols;

  uint kh_first, kh_step, kw_first, kw_step;
  phase_taps(a, pc.s.pad_h, pc.s.dilation_h, pc.s.stride_h, pc.s.KH, kh_first, kh_step);
  phase_taps(b, pc.s.pad_w, pc.s.dilation_w, pc.s.stride_w, pc.s.KW, kw_first, kw_step);

  uint lane = gl_SubgroupInvocationID;
  uint wcol[CT_PER_LANE];  // this lane's input channels c0 + lane, c0 + lane + SG, ... clamped to the group
  [[unroll]] for (int t = 0; t < CT_PER_LANE; ++t) wcol[t] = min(c0 + t * SG + lane, Cg - 1) * KK;

  float acc[CT][PT];
  [[unroll]] for (int i = 0; i < CT; ++i)
    [[unroll]] for (int r = 0; r < PT; ++r) acc[i][r] = 0.0;

  uint dy_image = (n * pc.s.O + group * Og) * P;
  for (uint kh = kh_first; kh < pc.s.KH; kh += kh_step) {
    int oh0 = int(i0) + tap_offset(a, pc.s.pad_h, pc.s.dilation_h, pc.s.stride_h, pc.s.KH, kh);
    for (uint kw = kw_first; kw < pc.s.KW; kw += kw_step) {
      int ow = int(j) + tap_offset(b, pc.s.pad_w, pc.s.dilation_w, pc.s.stride_w, pc.s.KW, kw);
      bool col_ok = uint(ow) < pc.s.OW;
      uint tap = kh * pc.s.KW + kw;
      for (uint o = 0; o < Og; ++o) {
        float v[PT];
        [[unroll]] for (int r = 0; r < PT; ++r) {
          int oh = oh0 + r;
          v[r] = 0.0;
          if (col_ok && uint(oh) < pc.s.OH) v[r] = LOAD(dy, dy_image + o * P + uint(oh) * pc.s.OW + uint(ow));
        }
        float mine[CT_PER_LANE];
        uint wo = (group * Og + o) * Cg * KK + tap;
        [[unroll]] for (int t = 0; t < CT_PER_LANE; ++t) mine[t] = LOAD(w, wo + wcol[t]);
        [[unroll]] for (int i = 0; i < CT; ++i) {
          float wv = subgroupBroadcast(mine[i / SG], i % SG);
          [[unroll]] for (int r = 0; r < PT; ++r) acc[i][r] = fma(wv, v[r], acc[i][r]);
        }
      }
    }
  }

  if (!live) return;
  uint HW = pc.s.H * pc.s.W, iw = b + pc.s.stride_w * j;
  [[unroll]] for (int i = 0; i < CT; ++i) {
    uint c = c0 + i;
    if (c >= Cg) break;
    [[unroll]] for (int r = 0; r < PT; ++r) {
      uint ih = a + pc.s.stride_h * (i0 + r);
      if (ih < pc.s.H) dx[(n * pc.s.C + group * Cg + c) * HW + ih * pc.s.W + iw] = acc[i][r];
    }
  }
}
