#pragma once
// The ViT encoder of RMTrack (section 3.2, eqs. 2-4):
//   T_0 = [t_cls; T] + E                         (2)  class token prepended, sinusoidal position embedding
//   T_i = MLP(MSA(T_{i-1})),  i = 1 .. b         (3)  pre-norm blocks: x + MSA(LN(x)), then x + MLP(LN(x))
//   y   = fc(LN(T_b))                            (4)  the final LayerNorm is here; fc is the caller's head
// The defaults are the paper's deep-narrow T2T-ViT-14 shape: b = 14 blocks, width 384, MLP 1152, 6 heads
// (head dimension 64), GELU. Blocks are pre-norm TransformerEncoderLayers, so their parameters carry PyTorch's
// names: <name>.blocks.<i>.self_attn.in_proj_weight, ....linear1.weight, ....norm1.weight, ...;
// plus <name>.cls_token [1, 1, C] and <name>.norm.{weight, bias}.
#include <cstdint>
#include <string>
#include <vector>

#include "layers/position_embedding.h"
#include "layers/transformer.h"
#include "runtime/graph.h"

namespace vkp {

struct VitConfig {
  int64_t depth = 14;      // b
  int64_t width = 384;     // hidden dim C
  int64_t mlp_dim = 1152;  // MLP hidden layer
  int64_t heads = 6;
  float dropout = 0.0f;  // on block outputs and inside the MLP (training graphs only)
  float layer_norm_eps = 1e-5f;
  Activation activation = Activation::GELU;
};

struct VitOutputs {
  Tensor cls;     // the class token after the final LayerNorm: [N, C]
  Tensor tokens;  // the whole sequence after the final LayerNorm, class token first: [N, 1 + T, C]
};

class VisionTransformer {
 public:
  // `name` prefixes every parameter ("backbone" gives "backbone.cls_token"); empty for none.
  VisionTransformer(Graph& g, const std::string& name, const VitConfig& config = {});

  // tokens [N, T, C] (the patch embeddings) -> eqs. 2-3 and the LN of eq. 4.
  VitOutputs operator()(Tensor tokens) const;

  VitConfig config;
  ClsToken cls_token;
  std::vector<TransformerEncoderLayer> blocks;
  LayerNorm norm;
};

}  // namespace vkp
