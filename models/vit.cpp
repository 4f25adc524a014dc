#include "models/vit.h"

#include "layers/ops/eltwise.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

namespace {

std::string scoped(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

const VitConfig& checked(const std::string& name, const VitConfig& c) {
  if (c.depth < 0 || c.width <= 0 || c.mlp_dim <= 0 || c.heads <= 0 || c.width % c.heads != 0)
    fail(
        "VisionTransformer '{}': depth {}, width {}, mlp_dim {}, heads {}: need depth >= 0, positive sizes and a "
        "width divisible by the heads",
        name, c.depth, c.width, c.mlp_dim, c.heads);
  return c;
}

// One block of eq. 3: a pre-norm encoder layer with the MLP's activation.
TransformerLayerConfig block_config(const VitConfig& c) {
  TransformerLayerConfig b;
  b.d_model = c.width;
  b.nhead = c.heads;
  b.dim_feedforward = c.mlp_dim;
  b.dropout = c.dropout;
  b.activation = c.activation;
  b.layer_norm_eps = c.layer_norm_eps;
  b.norm_first = true;
  return b;
}

}  // namespace

VisionTransformer::VisionTransformer(Graph& g, const std::string& name, const VitConfig& c)
    : config(checked(name, c)),
      cls_token(g, scoped(name, "cls_token"), c.width),
      norm(g, scoped(name, "norm"), c.width, c.layer_norm_eps) {
  blocks.reserve(size_t(c.depth));
  for (int64_t i = 0; i < c.depth; ++i)
    blocks.emplace_back(g, scoped(name, "blocks." + std::to_string(i)), block_config(c));
}

VitOutputs VisionTransformer::operator()(Tensor tokens) const {
  if (!tokens.valid() || tokens.rank() != 3 || tokens.dim(2) != config.width)
    fail("VisionTransformer: tokens '{}' have shape {}, expected [N, T, C] with C = width = {}",
         tokens.valid() ? tokens.name() : "", tokens.valid() ? shape_str(tokens.shape()) : "(invalid)", config.width);
  Graph& g = tokens.graph();
  // Eq. 2: the class token takes position 0 of the sinusoidal table, as in T2T-ViT.
  Tensor x = cls_token(tokens);
  x = add(x, sine_position_embedding_1d(g, x.dim(1), config.width));
  for (const TransformerEncoderLayer& block : blocks) x = block(x);  // eq. 3
  VitOutputs out;
  out.tokens = norm(x);  // the LN of eq. 4
  out.cls = reshape(slice(out.tokens, 1, 0, 1), {tokens.dim(0), config.width});
  return out;
}

}  // namespace vkp
