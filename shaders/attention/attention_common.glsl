// Shared by the attention kernels: bindings 0-4, the push constants, specialization constants 0-4 and the
// masked score of one (query, key) pair. Each query row saves one statistic for the backward: the log-sum-exp
// of its kept scores (softmax) or its sparsemax threshold tau. Masked keys are skipped, never exponentiated.
#ifndef VKPOSE_ATTENTION_COMMON_GLSL
#define VKPOSE_ATTENTION_COMMON_GLSL
#extension GL_EXT_control_flow_attributes : require
#define KIND_SOFTMAX 0u
#define KIND_SPARSEMAX 1u
layout(constant_id = 0) const uint KIND = KIND_SOFTMAX;
layout(constant_id = 1) const bool HAS_KEY_MASK = false;
layout(constant_id = 2) const bool HAS_ADD_MASK = false;
// The head dimensions are specialization constants, so loops over them unroll and rows live in registers.
// Every choice between code paths is one too: lavapipe runs both sides of a branch on a push constant.
layout(constant_id = 3) const uint D = 1;
layout(constant_id = 4) const uint DV = 1;
// A per-row kernel keeps at most CHUNK columns of a row in registers; wider rows are split into column
// chunks, one invocation each (the tiled kernels need D, DV <= CHUNK).
const uint CHUNK = 128;
const bool D_FITS = D <= CHUNK;
const bool DV_FITS = DV <= CHUNK;
const uint D_REG = D_FITS ? D : CHUNK;
const uint DV_REG = DV_FITS ? DV : CHUNK;

// q [B, H, Lq, D], k [B, H, Lk, D], v [B, H, Lk, Dv]; the masks are placeholders when absent (never read).
// A kernel with a texel variant (OPERAND_TEXELS 1, the multirow kernels) reads q, k and v as RGBA32F texel
// buffers through row_ops.glsl instead.
#ifndef OPERAND_TEXELS
#define OPERAND_TEXELS 0
#endif
#if !OPERAND_TEXELS
layout(std430, binding = 0) readonly buffer Q { float q[]; };
layout(std430, binding = 1) readonly buffer K { float k[]; };
layout(std430, binding = 2) readonly buffer V { float v[]; };
#endif
layout(std430, binding = 3) readonly buffer KeyMask { float key_mask[]; };  // [B, Lk], 0 = masked
layout(std430, binding = 4) readonly buffer AddMask { float add_mask[]; };  // strided as below

layout(push_constant) uniform Push {
  uint heads, lq, lk;
  uint rows;    // rows of the kernel: B * H * Lq (forward, dQ) or B * H * Lk (dK / dV)
  uint chunks;  // per-row kernels: column chunks per row, one invocation each
  float scale;
  uint mask_b, mask_h, mask_q, mask_k;  // additive-mask strides in elements, 0 along broadcast axes
} pc;

// At or below this a score is masked: finite, so that no kernel ever computes inf - inf.
const float kMaskedScore = -1.0e30;
const float kLowest = -3.402823466e38;

bool key_kept(uint b, uint j) { return !HAS_KEY_MASK || key_mask[b * pc.lk + j] != 0.0; }

float masked_score(float dot, uint b, uint h, uint i, uint j) {
  float s = dot * pc.scale;
  if (HAS_ADD_MASK) s += add_mask[b * pc.mask_b + h * pc.mask_h + i * pc.mask_q + j * pc.mask_k];
  return s;
}

bool score_kept(float s) { return s > kMaskedScore; }  // false for -inf and NaN

// The attention weight of a kept score from its row's saved statistic.
float attention_weight(float s, float stat) { return KIND == KIND_SOFTMAX ? exp(s - stat) : max(s - stat, 0.0); }

// d loss / d score from the weight, dP = dO . v and the row's delta (softmax: dO . O; sparsemax: the mean of
// dP over the row's support).
float score_grad(float w, float dp, float delta) { return KIND == KIND_SOFTMAX ? w * (dp - delta) : dp - delta; }
#endif
