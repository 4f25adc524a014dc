#include "models/poselectr.h"

#include <cmath>

#include "layers/graph_conv.h"
#include "layers/linear.h"
#include "layers/ops/attention.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/shape.h"
#include "layers/transformer.h"
#include "models/resnet50.h"
#include "runtime/error.h"

namespace vkp {

const char* poselectr_variant_name(PoseLecTrVariant v) {
  switch (v) {
    case PoseLecTrVariant::Legendre: return "legendre";
    case PoseLecTrVariant::Chebyshev: return "chebyshev";
    case PoseLecTrVariant::NoAttention: return "no-attention";
    case PoseLecTrVariant::NoDistillation: return "no-distillation";
  }
  return "?";
}

const char* poselectr_paper_name(PoseLecTrVariant v) {
  switch (v) {
    case PoseLecTrVariant::Legendre: return "PoseLecTr";
    case PoseLecTrVariant::Chebyshev: return "PoseLecTr+";
    case PoseLecTrVariant::NoAttention: return "PoseLecTr*";
    case PoseLecTrVariant::NoDistillation: return "PoseLecTr#";
  }
  return "?";
}

std::optional<PoseLecTrVariant> parse_poselectr_variant(const std::string& name) {
  for (auto v : {PoseLecTrVariant::Legendre, PoseLecTrVariant::Chebyshev, PoseLecTrVariant::NoAttention,
                 PoseLecTrVariant::NoDistillation})
    if (name == poselectr_variant_name(v)) return v;
  return std::nullopt;
}

void PoseLecTrConfig::apply(PoseLecTrVariant variant) {
  polynomial = variant == PoseLecTrVariant::Chebyshev ? GraphPolynomial::Chebyshev : GraphPolynomial::Legendre;
  spatial_attention = variant != PoseLecTrVariant::NoAttention;
  distillation_enabled = variant != PoseLecTrVariant::NoDistillation;
}

PoseLecTrConfig PoseLecTrConfig::demo() {
  PoseLecTrConfig c;
  c.image_height = c.image_width = 64;
  c.embed_dim = 32;
  c.graph_order = 2;
  c.encoder_sections = 2;
  c.heads = 4;
  c.bypass_dim = 32;
  c.decoder_feedforward = 64;
  c.distillation = {2, 2};  // 16 tokens -> 8: stride 3 would leave too few tokens for a second section
  c.dropout = 0.0f;
  c.lr = 1e-3;  // the demo trains for minutes, not the paper's 8 epochs of YCB-V
  c.batch = 16;
  // A quarter-width ResNet50: 4.7x faster steps on lavapipe, and in 16 minutes it trains 4x the steps the full width
  // does in 25, to a better held-out ADD(-S) (19.5% vs 15.0%, README's BOP table).
  c.backbone_width_divisor = 4;
  return c;
}

PoseLecTrConfig PoseLecTrConfig::tiny() {
  PoseLecTrConfig c = demo();
  c.image_height = c.image_width = 32;
  c.embed_dim = 16;
  c.heads = 2;
  c.bypass_dim = 16;
  c.decoder_feedforward = 32;
  c.batch = 2;
  return c;
}

namespace {

// One encoder section's spatial feature self-attention (eq. 10) with the residual and LayerNorm around it.
Tensor spatial_feature_attention(Graph& g, const std::string& name, Tensor x, const PoseLecTrConfig& c) {
  MultiheadAttention sfa(g, name + ".sfa", c.embed_dim, c.heads, true, AttentionKind::Sparsemax);
  LayerNorm norm(g, name + ".norm", c.embed_dim);
  return norm(add(x, sfa(x, x, x)));
}

}  // namespace

PoseLecTrOutputs build_poselectr(Graph& g, Tensor frames, const PoseLecTrConfig& c) {
  if (frames.rank() != 4 || frames.dim(1) != 3 || frames.dim(2) != c.image_height || frames.dim(3) != c.image_width)
    fail("poselectr: frames are {}, expected [B * T, 3, {}, {}]", shape_str(frames.shape()), c.image_height,
         c.image_width);
  if (c.frames < 1 || frames.dim(0) % c.frames != 0)
    fail("poselectr: {} frames is not a multiple of T = {}", frames.dim(0), c.frames);
  if (c.embed_dim % c.heads != 0 || c.bypass_dim % c.heads != 0)
    fail("poselectr: embed_dim {} and bypass_dim {} must be multiples of heads {}", c.embed_dim, c.bypass_dim,
         c.heads);
  const int64_t batch = frames.dim(0) / c.frames;

  // Sec. 3.1: ResNet50's first three blocks; each layer3 pixel is a graph node with 1024 channels (/ the divisor).
  Tensor features = build_resnet50(g, frames,
                                   {.stop_after = ResNet50Stage::Layer3,
                                    .prefix = "backbone.",
                                    .width_divisor = c.backbone_width_divisor})
                        .layer3;
  const int64_t channels = features.dim(1), nodes = features.dim(2) * features.dim(3);
  Tensor pixels = transpose(reshape(features, {frames.dim(0), channels, nodes}), 1, 2);  // [B T, N, c]

  // Eq. 1: F_t = FC(flatten(features)), N x d per frame.
  Tensor embedded = Linear(g, "poselectr.embedding", channels, c.embed_dim)(pixels);
  // Eqs. 2-8: the pixel graph of each frame and its Legendre (or Chebyshev) convolution, added as the spatial
  // graph Laplacian embedding.
  Tensor laplacian = GraphPolyConv::feature_laplacian(embedded);
  GraphPolyConv graph_conv(g, "poselectr.graph_conv", c.embed_dim, c.embed_dim, c.graph_order, c.polynomial);
  Tensor embedding = add(embedded, relu(graph_conv(laplacian, embedded)));

  PoseLecTrOutputs out;
  out.embedding = embedding;
  // The T N tokens of a sample in one sequence (frames adjacent).
  Tensor x = reshape(embedding, {batch, c.frames * nodes, c.embed_dim});
  std::vector<Tensor> bypassed;
  for (int s = 0; s < c.encoder_sections; ++s) {
    const std::string name = "poselectr.encoder." + std::to_string(s);
    if (c.spatial_attention) x = spatial_feature_attention(g, name, x, c);
    // Sec. 3.6: a 1x1 convolution over the tokens (a per-token linear map) to d_sk channels.
    bypassed.push_back(Linear(g, name + ".bypass", c.embed_dim, c.bypass_dim)(x));
    out.section_lengths.push_back(x.dim(1));
    // Eq. 11: the next section sees the distilled sequence.
    if (c.distillation_enabled && s + 1 < c.encoder_sections)
      x = SelfAttentionDistillation(g, name + ".distill", c.embed_dim, c.distillation)(x);
  }
  Tensor memory = bypassed.size() == 1 ? bypassed[0] : concat(bypassed, 1);  // Fig. 2 (3): all sections merged
  out.encoder_memory = memory;

  // Sec. 3.6: the decoder attends from one learned pose query to the encoder memory.
  Tensor query = g.parameter("poselectr.pose_query", {1, 1, c.bypass_dim}, Init::normal(0.0, 1.0));
  Tensor tgt = expand(query, {batch, 1, c.bypass_dim});
  TransformerLayerConfig layer{.d_model = c.bypass_dim,
                               .nhead = c.heads,
                               .dim_feedforward = c.decoder_feedforward,
                               .dropout = c.dropout};
  for (int l = 0; l < c.decoder_layers; ++l)
    tgt = TransformerDecoderLayer(g, "poselectr.decoder.layers." + std::to_string(l), layer)(tgt, memory);
  Tensor pose_feature = reshape(tgt, {batch, c.bypass_dim});
  out.rotation6d = Linear(g, "poselectr.head.rotation", c.bypass_dim, 6)(pose_feature);
  out.translation = Linear(g, "poselectr.head.translation", c.bypass_dim, 3)(pose_feature);
  return out;
}

}  // namespace vkp
