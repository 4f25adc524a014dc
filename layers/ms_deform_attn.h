#pragma once
// MSDeformAttn, Deformable DETR's multi-scale deformable attention module (Zhu et al. 2021, section 4.1 and
// eq. 3), with its parameter names and initialization, as PoET and STPose use it. Each query predicts, per
// head, level and point, a sampling offset (sampling_offsets) and an attention weight (attention_weights,
// softmax over the L * P samples of a head); values are value_proj of the flattened multi-level input; the
// sampled heads are merged by output_proj. The sampling core is layers/ops/deformable_attention.h.
#include <cstdint>
#include <string>
#include <vector>

#include "layers/ops/deformable_attention.h"
#include "runtime/graph.h"

namespace vkp {

// Defaults: Deformable DETR's (d_model 256, 4 levels, 8 heads, 4 points), which PoET keeps.
struct MSDeformAttnConfig {
  int64_t d_model = 256;
  int64_t n_levels = 4;
  int64_t n_heads = 8;
  int64_t n_points = 4;
  DeformValueGrad value_grad = DeformValueGrad::Auto;
};

// nn.Linear pairs in PyTorch's layout: weight [out, in], bias [out].
struct MSDeformAttnWeights {
  Tensor sampling_offsets_weight, sampling_offsets_bias;    // [M L P 2, C], [M L P 2]
  Tensor attention_weights_weight, attention_weights_bias;  // [M L P, C], [M L P]
  Tensor value_proj_weight, value_proj_bias;                // [C, C], [C]
  Tensor output_proj_weight, output_proj_bias;              // [C, C], [C]
};

class MSDeformAttn {
 public:
  // Declares <name>.sampling_offsets.{weight,bias}, .attention_weights.*, .value_proj.*, .output_proj.* with
  // Deformable DETR's _reset_parameters: offset weights 0 and the polar-grid bias (below), attention weights
  // and bias 0, xavier-uniform value / output projections with zero biases.
  MSDeformAttn(Graph& g, const std::string& name, MSDeformAttnConfig config = {});
  // Over existing tensors (loaded weights, test inputs).
  MSDeformAttn(MSDeformAttnConfig config, MSDeformAttnWeights weights);

  // query [N, Lq, C]; reference_points [N, Lq, L, 2] (x, y in [0, 1]: loc = ref + offset / (W_l, H_l)) or
  // [N, Lq, L, 4] boxes (cx, cy, w, h: loc = ref_xy + offset / P * ref_wh * 0.5); input_flatten [N, S, C] with
  // S = sum_l H_l W_l; input_padding_mask [N, S] or invalid: 1 keeps a position, 0 zeroes its value (the
  // opposite sense of PyTorch's boolean mask, where True means padding). Returns [N, Lq, C].
  Tensor operator()(Tensor query, Tensor reference_points, Tensor input_flatten,
                    const std::vector<SpatialShape>& spatial_shapes, Tensor input_padding_mask = {}) const;

  // The initial sampling_offsets bias [M, L, P, 2]: head m points along angle 2 pi m / M, scaled so the larger
  // of |x|, |y| is 1, times (p + 1) for point p, the same on every level.
  static std::vector<float> polar_grid_bias(int64_t n_heads, int64_t n_levels, int64_t n_points);

  MSDeformAttnConfig config;
  MSDeformAttnWeights weights;
};

}  // namespace vkp
