#pragma once
// PoseLecTr ("PoseLecTr: graph Legendre convolution ..."): 6D object pose from T RGB frames.
//   frames -> ResNet50 up to layer3 (sec. 3.1) -> per-pixel FC embedding of width d (eq. 1)
//   -> pixel graph: cosine-similarity adjacency, normalized + rescaled Laplacian, Legendre convolution of order K
//      (eqs. 2-8), added to the embedding as its spatial graph Laplacian embedding (sec. 3.2)
//   -> encoder of stacked sections (sec. 3.3-3.5, Fig. 2): multi-head spatial feature self-attention with Sparsemax
//      (eq. 10), a 1x1-conv bypass of each section's output to d_sk channels (sec. 3.6), and self-attention
//      distillation (eq. 11) shortening the sequence for the next section; the encoder output concatenates all
//      sections' bypassed feature maps along the token axis
//   -> decoder of two multi-head attention layers over one learned pose query (sec. 3.6)
//   -> pose head: a 6D rotation (first two columns of R, Zhou et al.) and a 3-vector translation.
// The paper's ablation variants are flags: Chebyshev polynomials (PoseLecTr+), no spatial self-attention
// (PoseLecTr*), no distillation (PoseLecTr#).
#include <optional>
#include <string>
#include <vector>

#include "layers/distillation.h"
#include "layers/ops/graph.h"
#include "runtime/graph.h"

namespace vkp {

enum class PoseLecTrVariant { Legendre, Chebyshev, NoAttention, NoDistillation };
const char* poselectr_variant_name(PoseLecTrVariant v);  // "legendre", "chebyshev", "no-attention", ...
const char* poselectr_paper_name(PoseLecTrVariant v);    // "PoseLecTr", "PoseLecTr+", "PoseLecTr*", "PoseLecTr#"
std::optional<PoseLecTrVariant> parse_poselectr_variant(const std::string& name);

struct PoseLecTrConfig {
  // Architecture. The paper names no widths, heads or section count; these are the choices made here.
  int frames = 1;                 // T (the paper's chi is T x N x c)
  int image_height = 224, image_width = 224;
  int64_t embed_dim = 256;        // d (eq. 1)
  int graph_order = 3;            // K (eqs. 7-8)
  int encoder_sections = 3;       // Fig. 2: each later section sees the distilled (shorter) sequence
  int64_t heads = 8;
  int64_t bypass_dim = 256;       // d_sk (sec. 3.6); also the decoder width
  int64_t decoder_feedforward = 1024;
  int decoder_layers = 2;         // sec. 3.6: "two sequentially layered multiheaded attention mechanisms"
  DistillationOptions distillation{3, 3};  // sec. 3.5: average pooling with stride 3
  float dropout = 0.1f;
  int backbone_width_divisor = 1;  // ResNet50Config::width_divisor (1: the paper's ResNet50)

  // Ablation flags (sec. 4.5).
  GraphPolynomial polynomial = GraphPolynomial::Legendre;  // Chebyshev: PoseLecTr+
  bool spatial_attention = true;                           // false: PoseLecTr*
  bool distillation_enabled = true;                        // false: PoseLecTr#

  // Training (sec. 4.3): Adam, lr 1e-4 halved every epoch, 8 epochs with early stopping, batch 32.
  double lr = 1e-4;
  double lr_decay_per_epoch = 0.5;
  int epochs = 8;
  int early_stopping_patience = 2;
  int batch = 32;

  void apply(PoseLecTrVariant variant);  // sets the three ablation flags
  // A size lavapipe trains in minutes: 64x64 crops (a 4x4 = 16-node graph after layer3), ResNet50 widths / 4,
  // d = 32, K = 2, 2 sections.
  static PoseLecTrConfig demo();
  // The smallest config for shape tests: 32x32 crops (2x2 nodes), d = 16.
  static PoseLecTrConfig tiny();
};

struct PoseLecTrOutputs {
  Tensor rotation6d;      // [B, 6]: R's first column then its second (before Gram-Schmidt)
  Tensor translation;     // [B, 3], in whatever units the trainer's targets use
  Tensor embedding;       // [B * T, N, d] after the graph convolution
  Tensor encoder_memory;  // [B, sum of section lengths, d_sk]
  std::vector<int64_t> section_lengths;
};

// `frames` is [B * T, 3, H, W] with the T frames of each sample adjacent. Parameters under "poselectr." and
// "backbone." (torchvision's ResNet50 names, so ImageNet weights load).
PoseLecTrOutputs build_poselectr(Graph& g, Tensor frames, const PoseLecTrConfig& config);

}  // namespace vkp
