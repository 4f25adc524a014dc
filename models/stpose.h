#pragma once
// STPose: PoET (Jantos et al. 2022) with the encoder's token sparsification (TAS, sec. 3.5.1) and encoder
// cross-layer connection (ECN, sec. 3.5.2).
//   image -> ResNet50 layer2/3/4 (strides 8, 16, 32) + a 3x3 stride-2 conv on layer4 (stride 64), each projected to
//   the hidden width by a 1x1 (the extra level: that 3x3) conv + GroupNorm(32); 2-D sine position embedding plus a
//   learned level embedding
//   -> deformable encoder (MSDeformAttn self-attention over the 4 flattened levels); with TAS a scoring network picks
//      the top k% tokens each encoder layer updates, the others pass through (eq. 3); with ECN encoder i+3 reads the
//      fusion of encoders i and i+2
//   -> object queries from boxes (one per object: sine box embedding -> Linear + LayerNorm -> query position and
//      content), the box as the deformable decoder's reference (PoET's "bbox mode")
//   -> deformable decoder; after every decoder layer a translation head (3) and a rotation head (6-D, Gram-Schmidt),
//      class-specific (one output per object class, picked by the query's class) or class-agnostic.
// "DCN" of the paper's table 2 is the deformable sampling: with dcn off the sampling offsets are not learned (the
// trainer leaves sampling_offsets out of the optimizer, stpose_trainable_parameters), so every attention samples a
// fixed grid around its reference point, a regular (dilated) kernel.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "layers/ops/deformable_attention.h"
#include "runtime/graph.h"

namespace vkp {

// Defaults are PoET's (its paper, sec. 4, and the released YCB-V config) which STPose keeps (sec. 4.1): hidden 256,
// FFN 1024, 8 heads, 4 levels, 4 points, 6 + 6 layers, dropout 0.1, AdamW lr 2e-4, weight decay 1e-4, gradient
// clip 0.1, both loss weights 1.
// What the translation head regresses. Metres is PoET's (and STPose's) t. BoxCode is this project's departure: the
// translation relative to the query's box, as PoseLecTr's crops have it (box_translation_code in
// trainers/bop_pose/common.h: the projected centre's offset from the box centre in box sides, and tz times the box
// side over fx times the diameter), so the head reads the geometry the box already fixes instead of having to
// learn it from the sine box embedding. The trainer decodes it to metres in the query's box.
enum class STPoseTranslation { Metres, BoxCode };
const char* stpose_translation_name(STPoseTranslation t);  // "metres", "box"

struct STPoseConfig {
  int image_height = 480, image_width = 640;  // YCB-V's full frames
  int64_t hidden = 256;
  int64_t ffn = 1024;
  int64_t heads = 8;
  int64_t levels = 4;  // strides 8, 16, 32, 64
  int64_t points = 4;
  int encoder_layers = 6, decoder_layers = 6;
  int64_t group_norm_groups = 32;
  float dropout = 0.1f;
  int backbone_width_divisor = 1;  // ResNet50Config::width_divisor (1: PoET's ResNet50)
  int64_t queries = 10;  // object queries per image (padded; PoET's n_queries for YCB-V)
  int64_t classes = 21;  // YCB-V's objects; only used by class-specific heads
  bool class_specific = true;

  // The paper's table 2 switches.
  bool dcn = true, tas = true, ecn = true;
  // The paper gives no k; Sparse DETR's 10% (see layers/token_sparsification.h).
  double keep_ratio = 0.1;

  STPoseTranslation translation = STPoseTranslation::Metres;
  // The translation head predicts (target - mean) / std per axis, the target being t in metres or the box code; the
  // trainer sets these from its training set.
  std::array<float, 3> translation_mean{0, 0, 0}, translation_std{1, 1, 1};

  double lr = 2e-4, weight_decay = 1e-4, clip_grad_norm = 0.1;
  double translation_loss_weight = 1.0, rotation_loss_weight = 1.0;
  int batch = 2;
  int epochs = 50;

  // A size lavapipe trains in minutes: 96x96 images (12x12, 6x6, 3x3, 2x2 tokens), hidden 64, FFN 128, 4 heads,
  // 3 encoder layers (ECN needs three) and 2 decoder layers, 4 queries, no dropout, the box-code translation.
  static STPoseConfig demo();
  // The smallest for shape and training tests: 32x32 images (4x4, 2x2, 1x1, 1x1 tokens), hidden 32, 2 heads, 2 points,
  // 3 + 1 layers.
  static STPoseConfig tiny();
};

struct STPoseInputs {
  Tensor image;         // [B, 3, H, W], ImageNet-normalized
  Tensor boxes;         // [B, Q, 4]: cx, cy, w, h in [0, 1] of the image
  Tensor box_embedding; // [B, Q, 2 hidden]: sine_box_embedding(boxes, hidden / 2)
  Tensor query_mask;    // [B, Q]: 1 a real query, 0 padding
  Tensor class_onehot;  // [B, Q, classes] (class-specific heads only)
};

struct STPoseOutputs {
  std::vector<Tensor> translation;    // per decoder layer [B, Q, 3]: metres, or the box code (config.translation)
  std::vector<Tensor> translation_z;  // per decoder layer [B, Q, 3]: the head's standardized output
  std::vector<Tensor> rotation;     // per decoder layer [B, Q, 3, 3]
  Tensor memory;                    // encoder output [B, S, hidden]
  std::vector<SpatialShape> shapes;
  int64_t tokens = 0, kept_tokens = 0;  // S, and the tokens each encoder layer updates
};

// Parameters: "backbone." (torchvision's ResNet50 names), "input_proj.<l>.{0,1}", "transformer.*" (Deformable
// DETR's), "translation_head.<l>", "rotation_head.<l>".
STPoseOutputs build_stpose(Graph& g, const STPoseInputs& in, const STPoseConfig& config);

// The encoder alone over flattened features src [B, S, hidden] of the given levels with their position embedding
// pos [B, S, hidden] (the benchmark times it with and without TAS). Returns the memory [B, S, hidden]; `kept`, when
// given, receives the tokens each encoder layer updates.
Tensor build_stpose_encoder(Graph& g, Tensor src, Tensor pos, const std::vector<SpatialShape>& shapes,
                            const STPoseConfig& config, int64_t* kept = nullptr);

// Names of the parameters the optimizer updates: those with a gradient (call after backward; BatchNorm running
// statistics have none), less the sampling offsets when dcn is off.
std::vector<std::string> stpose_trainable_parameters(const Graph& g, const STPoseConfig& config);

}  // namespace vkp
