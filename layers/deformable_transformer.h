#pragma once
// Deformable DETR's encoder and decoder layers (Zhu et al. 2021, section 4.1, post-norm, with its parameter names),
// which PoET and STPose stack: the encoder layer is multi-scale deformable self-attention over the flattened feature
// levels, the decoder layer self-attention among the object queries then deformable cross-attention to the memory.
//   encoder: src = norm1(src + self_attn(src + pos, ref, value_map)); src = norm2(src + linear2(relu(linear1(src))))
//   decoder: t = norm2(t + self_attn(t + qpos, t + qpos, t)); t = norm1(t + cross_attn(t + qpos, ref, memory));
//            t = norm3(t + linear2(relu(linear1(t))))
// (Deformable DETR numbers the decoder's norms in that order.) Dropout on each sublayer output and inside the FFN.
#include <cstdint>
#include <string>
#include <vector>

#include "layers/linear.h"
#include "layers/ms_deform_attn.h"
#include "layers/ops/attention.h"
#include "layers/transformer.h"
#include "runtime/graph.h"

namespace vkp {

// Deformable DETR's defaults, which PoET keeps (d_model 256, FFN 1024, 8 heads, 4 levels, 4 points, dropout 0.1).
struct DeformableLayerConfig {
  int64_t d_model = 256;
  int64_t d_ffn = 1024;
  int64_t n_heads = 8;
  int64_t n_levels = 4;
  int64_t n_points = 4;
  float dropout = 0.1f;
};

class DeformableEncoderLayer {
 public:
  // <name>.self_attn.*, <name>.norm1, <name>.linear1, <name>.linear2, <name>.norm2.
  DeformableEncoderLayer(Graph& g, const std::string& name, DeformableLayerConfig config = {});
  // src [N, Lq, C] the tokens updated (all of them, or TAS's kept ones), pos [N, Lq, C] their position embedding,
  // reference_points [N, Lq, L, 2]; value_map [N, S, C] the whole flattened feature map (src itself when dense).
  Tensor operator()(Tensor src, Tensor pos, Tensor reference_points, Tensor value_map,
                    const std::vector<SpatialShape>& shapes) const;

  DeformableLayerConfig config;
  MSDeformAttn self_attn;
  LayerNorm norm1, norm2;
  Linear linear1, linear2;
};

class DeformableDecoderLayer {
 public:
  // <name>.cross_attn.*, <name>.norm1, <name>.self_attn.* (nn.MultiheadAttention), <name>.norm2, <name>.linear1,
  // <name>.linear2, <name>.norm3.
  DeformableDecoderLayer(Graph& g, const std::string& name, DeformableLayerConfig config = {});
  // tgt, query_pos [N, Q, C]; reference_points [N, Q, L, 2 or 4]; memory [N, S, C]; query_mask [N, Q] (1 a real
  // query, 0 padding: padded queries are no key of the self-attention) or invalid.
  Tensor operator()(Tensor tgt, Tensor query_pos, Tensor reference_points, Tensor memory,
                    const std::vector<SpatialShape>& shapes, Tensor query_mask = {}) const;

  DeformableLayerConfig config;
  MSDeformAttn cross_attn;
  LayerNorm norm1;
  MultiheadAttention self_attn;
  LayerNorm norm2;
  Linear linear1, linear2;
  LayerNorm norm3;
};

}  // namespace vkp
