#pragma once
// nn.GroupNorm (Wu and He 2018) over [N, C, H, W] (any trailing spatial axes): the C channels in G groups of C/G,
// each group of each sample normalized over its C/G * H * W values (biased variance), then a per-channel affine
// <name>.weight (ones) and <name>.bias (zeros), both [C]. Deformable DETR's input projections use GroupNorm(32).
// Built from layer_norm over the group's contiguous values (no backward kernel of its own).
#include <cstdint>
#include <string>

#include "runtime/graph.h"

namespace vkp {

// gamma and beta [C] or invalid (no scale / no shift).
Tensor group_norm(Tensor x, int64_t groups, Tensor gamma, Tensor beta, float eps = 1e-5f);

class GroupNorm {
 public:
  GroupNorm(Graph& g, const std::string& name, int64_t groups, int64_t channels, float eps = 1e-5f);
  Tensor operator()(Tensor x) const;

  int64_t groups = 0;
  Tensor weight, bias;
  float eps = 1e-5f;
};

}  // namespace vkp
