#pragma once
// Position embeddings and the class token of transformer encoders.
//
// The sinusoidal tables depend only on shapes, so they are computed on the host (in double) and enter the graph as
// constants; adding one to a batch is a broadcasting add.
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/graph.h"

namespace vkp {

// Vaswani et al. 2017, section 3.5: PE(pos, 2i) = sin(pos / T^(2i / C)), PE(pos, 2i + 1) = cos(pos / T^(2i / C)),
// T the temperature (10000), positions 0 .. length-1, channels interleaved sin, cos (an odd C ends with a sine).
// Row-major [length, channels].
std::vector<float> sine_table_1d(int64_t length, int64_t channels, double temperature = 10000.0);
// The table as a constant [length, channels] of graph `g`.
Tensor sine_position_embedding_1d(Graph& g, int64_t length, int64_t channels, double temperature = 10000.0);

// DETR's PositionEmbeddingSine (Carion et al. 2020) for an H x W map without padding: the first C/2 channels
// encode the row y, the last C/2 the column x, each as interleaved sin(p / T^(2i / (C/2))), cos(...) with
// p = y + 1 (x + 1). With `normalize`, p = (p + offset) / (extent + 1e-6) * scale: DETR uses offset 0,
// Deformable DETR offset -0.5; scale 2 pi. C must be even.
struct SinePosition2dOptions {
  double temperature = 10000.0;
  bool normalize = false;
  double scale = 6.283185307179586;  // 2 pi
  double offset = 0.0;
  bool channels_first = false;  // false: [H*W, C] (token layout, y major); true: [C, H, W] (DETR's, per image)
};
std::vector<float> sine_table_2d(int64_t height, int64_t width, int64_t channels, const SinePosition2dOptions& o = {});
Tensor sine_position_embedding_2d(Graph& g, int64_t height, int64_t width, int64_t channels,
                                  const SinePosition2dOptions& o = {});

// Deformable DETR's sine embedding of boxes (get_proposal_pos_embed), which PoET uses for its box queries: each of
// the 4 box numbers b (cx, cy, w, h in [0, 1] of the image) becomes `feats` channels sin / cos(2 pi b / T^(2 floor(i/2)
// / feats)), interleaved, the 4 blocks concatenated: boxes [count * 4] -> [count, 4 * feats] row-major. Computed on
// the host: the boxes are inputs known before each step.
std::vector<float> sine_box_embedding(const std::vector<float>& boxes, int64_t feats, double temperature = 10000.0);

// A learned table <name> of [max_length, channels] (normal, std 0.02 as ViT's trunc_normal_): x [B, L, C] plus
// its first L rows, L <= max_length.
class LearnedPositionEmbedding {
 public:
  LearnedPositionEmbedding(Graph& g, const std::string& name, int64_t max_length, int64_t channels);
  Tensor operator()(Tensor x) const;
  // The first `length` rows, [length, channels].
  Tensor table(int64_t length) const;

  Tensor weight;
};

// DETR's PositionEmbeddingLearned: <name>.row_embed and <name>.col_embed, each [max_extent, C/2], U(0, 1); the
// embedding of (y, x) is [col_embed[x], row_embed[y]]. Returns [H*W, C] (token layout) for H, W <= max_extent.
class LearnedPositionEmbedding2d {
 public:
  LearnedPositionEmbedding2d(Graph& g, const std::string& name, int64_t max_extent, int64_t channels);
  Tensor operator()(int64_t height, int64_t width) const;

  Tensor row_embed, col_embed;
};

// ViT's class token (Dosovitskiy et al. 2021, eq. 1): a learned <name> of [1, 1, C] (normal, std 0.02),
// prepended to every sequence of the batch: x [B, L, C] -> [B, 1 + L, C].
class ClsToken {
 public:
  ClsToken(Graph& g, const std::string& name, int64_t channels);
  Tensor operator()(Tensor x) const;

  Tensor token;
};

}  // namespace vkp
