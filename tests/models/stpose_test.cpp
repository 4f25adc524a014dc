// STPose: the TAS-sparsified deformable encoder layer (untouched tokens pass through bit-exactly, kept
// tokens are the layer's output, their gradients against finite differences), the tiny model's shapes, DCN's
// switch, and a short training run whose loss falls.
#include "models/stpose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numeric>

#include "layers/deformable_transformer.h"
#include "layers/module_check.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/position_embedding.h"
#include "layers/token_sparsification.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "test_support.h"
#include "trainers/bop_pose/stpose.h"

namespace vkp {
namespace {

// The sparse encoder layer: N 2, levels 3x3 and 2x1 (S 11), C 8, 2 heads, 2 points, k 40% (K 4).
constexpr int64_t kN = 2, kS = 11, kC = 8, kK = 4;
const std::vector<SpatialShape> kShapes = {{3, 3}, {1, 2}};

struct SparseLayer {
  Graph g{test::device(), Graph::Mode::Eager};
  TokenSparsification tas;
  DeformableEncoderLayer layer;
  Tensor x, y, updated, kept_index;

  SparseLayer(const std::vector<float>& xv, ScoreGradient mode)
      : tas(g, "tas", {.d_model = kC, .hidden = 5, .keep_ratio = 0.4, .score_gradient = mode}),
        layer(g, "layer", {.d_model = kC, .d_ffn = 12, .n_heads = 2, .n_levels = 2, .n_points = 2, .dropout = 0.0f}) {
    test::randomize_parameters(g, 500, -0.5, 0.5);
    std::vector<float> ref;
    for (const SpatialShape& l : kShapes)
      for (int64_t yy = 0; yy < l.h; ++yy)
        for (int64_t xx = 0; xx < l.w; ++xx)
          for (size_t k = 0; k < kShapes.size(); ++k)
            ref.push_back(float((xx + 0.5) / double(l.w))), ref.push_back(float((yy + 0.5) / double(l.h)));
    std::vector<float> refs;
    for (int64_t n = 0; n < kN; ++n) refs.insert(refs.end(), ref.begin(), ref.end());
    x = g.constant("x", {kN, kS, kC}, xv, true);
    Tensor pos = g.constant("pos", {kN, kS, kC}, test::random_floats(size_t(kN * kS * kC), 41));
    Tensor refp = g.constant("ref", {kN, kS, 2, 2}, refs);
    y = tas(x, {pos, refp}, [&](const SelectedTokens& t) {
      kept_index = t.selection.index;
      updated = layer(t.tokens, t.side[0], t.side[1], t.full, kShapes);
      return updated;
    });
  }
};

TEST(STPose, SparseEncoderLayerPassesUntouchedTokensBitExactly) {
  const std::vector<float> xv = test::random_floats(size_t(kN * kS * kC), 40);
  SparseLayer s(xv, ScoreGradient::StraightThrough);
  ASSERT_EQ(s.updated.shape(), (Shape{kN, kK, kC}));
  std::vector<float> y = s.g.read(s.y), u = s.g.read(s.updated);
  std::vector<int32_t> kept = s.g.read_int(s.kept_index);
  std::vector<bool> is_kept(size_t(kN * kS), false);
  for (size_t j = 0; j < kept.size(); ++j) {
    is_kept[size_t(kept[j])] = true;
    // Eq. 3: a kept token's new value is the encoder layer's output for it.
    EXPECT_EQ(std::memcmp(&y[size_t(kept[j]) * kC], &u[j * kC], kC * sizeof(float)), 0) << "kept row " << kept[j];
  }
  for (int64_t row = 0; row < kN * kS; ++row) {
    if (is_kept[size_t(row)]) continue;
    EXPECT_EQ(std::memcmp(&y[size_t(row * kC)], &xv[size_t(row * kC)], kC * sizeof(float)), 0)
        << "untouched row " << row << " changed";
  }
}

// ScoreGradient::None makes the backward the exact gradient of eq. 3 for a fixed selection, which central differences
// of the layer (rebuilt per perturbation) measure; checked on the selected tokens' elements.
TEST(STPose, SparseEncoderLayerSelectedTokenGradientsMatchFiniteDifferences) {
  std::vector<float> xv = test::random_floats(size_t(kN * kS * kC), 40);
  const std::vector<float> w = test::random_floats(size_t(kN * kS * kC), 42);
  SparseLayer s(xv, ScoreGradient::None);
  s.g.backward_from(s.y, s.g.constant("w", s.y.shape(), w));
  const std::vector<float> grad = s.g.read(s.g.grad(s.x));
  const std::vector<int32_t> kept = s.g.read_int(s.kept_index);
  auto objective = [&]() {
    SparseLayer p(xv, ScoreGradient::None);
    if (p.g.read_int(p.kept_index) != kept) return std::nan("");  // the perturbation changed the selection
    std::vector<float> y = p.g.read(p.y);
    double sum = 0;
    for (size_t i = 0; i < y.size(); ++i) sum += double(y[i]) * double(w[i]);
    return sum;
  };
  const float step = 1e-2f;
  int checked = 0;
  for (size_t j = 0; j < kept.size(); j += 2)
    for (int64_t c = 0; c < kC; c += 3) {
      const size_t at = size_t(kept[j]) * kC + size_t(c);
      const float keep = xv[at];
      xv[at] = keep + step;
      const double up = objective();
      xv[at] = keep - step;
      const double down = objective();
      xv[at] = keep;
      ASSERT_TRUE(std::isfinite(up) && std::isfinite(down)) << "selection moved at element " << at;
      const double want = (up - down) / (2 * double(step));
      EXPECT_NEAR(grad[at], want, 2e-2 * (1 + std::abs(want))) << "kept row " << kept[j] << " channel " << c;
      ++checked;
    }
  EXPECT_GE(checked, 8);
}

STPoseInputs tiny_inputs(Graph& g, const STPoseConfig& c, int64_t b) {
  STPoseInputs in;
  const int64_t q = c.queries;
  in.image = g.input("image", {b, 3, c.image_height, c.image_width});
  in.boxes = g.input("boxes", {b, q, 4});
  in.box_embedding = g.input("box_embedding", {b, q, 2 * c.hidden});
  in.query_mask = g.input("query_mask", {b, q});
  in.class_onehot = g.input("class_onehot", {b, q, c.classes});
  std::vector<float> boxes;
  for (int64_t i = 0; i < b * q; ++i) boxes.insert(boxes.end(), {0.3f + 0.1f * float(i % 3), 0.5f, 0.2f, 0.3f});
  std::vector<float> onehot(size_t(b * q * c.classes), 0.0f);
  for (int64_t i = 0; i < b * q; ++i) onehot[size_t(i * c.classes + i % c.classes)] = 1.0f;
  g.write(in.image, test::random_floats(size_t(in.image.numel()), 7));
  g.write(in.boxes, boxes);
  g.write(in.box_embedding, sine_box_embedding(boxes, c.hidden / 2));
  g.write(in.query_mask, std::vector<float>(size_t(b * q), 1.0f));
  g.write(in.class_onehot, onehot);
  return in;
}

TEST(STPose, TinyModelShapesAndTokens) {
  STPoseConfig c = STPoseConfig::tiny();
  Graph g(test::device(), Graph::Mode::Eager);
  g.training = false;
  STPoseOutputs out = build_stpose(g, tiny_inputs(g, c, 2), c);
  // 32x32: 4x4, 2x2, 1x1 and 1x1 tokens; TAS keeps floor(0.1 * 22).
  EXPECT_EQ(out.tokens, 22);
  EXPECT_EQ(out.kept_tokens, 2);
  EXPECT_EQ(out.memory.shape(), (Shape{2, 22, c.hidden}));
  ASSERT_EQ(out.translation.size(), size_t(c.decoder_layers));
  EXPECT_EQ(out.translation.back().shape(), (Shape{2, c.queries, 3}));
  EXPECT_EQ(out.rotation.back().shape(), (Shape{2, c.queries, 3, 3}));
  for (float v : g.read(out.rotation.back())) ASSERT_TRUE(std::isfinite(v));
  // Without DCN the optimizer leaves the sampling offsets alone.
  g.backward(sum(out.translation.back()));
  std::vector<std::string> all = stpose_trainable_parameters(g, c);
  EXPECT_GT(all.size(), 100u);
  c.dcn = false;
  std::vector<std::string> fixed = stpose_trainable_parameters(g, c);
  EXPECT_LT(fixed.size(), all.size());
  for (const std::string& n : fixed) EXPECT_EQ(n.find("sampling_offsets"), std::string::npos) << n;
}

// Two fixed images, two objects each; the loss after 16 steps must be well below the first.
TEST(STPose, ShortTrainingRunLossFalls) {
  STPoseConfig c = STPoseConfig::tiny();
  c.batch = 2;
  c.queries = 2;
  c.classes = 2;
  c.lr = 1e-3;
  c.clip_grad_norm = 1.0;
  c.translation = STPoseTranslation::Metres;  // PoET's target, standardized by these:
  c.translation_mean = {0.0f, 0.0f, 0.6f};
  c.translation_std = {0.1f, 0.1f, 0.1f};
  std::vector<STPoseImage> images(2);
  for (int i = 0; i < 2; ++i) {
    STPoseImage& im = images[size_t(i)];
    im.width_px = im.height_px = 32;
    im.image = test::random_floats(size_t(3 * 32 * 32), 70 + uint64_t(i));
    for (int k = 0; k < 2; ++k) {
      STPoseInstance inst;
      inst.obj_id = k + 1, inst.class_index = k;
      inst.gt.R = Eigen::AngleAxisd(0.4 + 0.5 * i + 0.3 * k, Eigen::Vector3d(1, 2 - k, 0.5 * i).normalized()).toRotationMatrix();
      inst.gt.t_m = Eigen::Vector3d(0.05 * (k - 0.5), 0.03 * i, 0.55 + 0.1 * k);
      inst.box_px = {4.0 + 14 * k, 5.0 + 10 * i, 10, 12};
      im.instances.push_back(inst);
    }
  }
  std::vector<STPoseQueries> batch;
  for (const STPoseImage& im : images) {
    STPoseQueries q{&im, {}};
    for (const STPoseInstance& inst : im.instances)
      q.boxes.push_back({float((inst.box_px[0] + inst.box_px[2] / 2) / 32), float((inst.box_px[1] + inst.box_px[3] / 2) / 32),
                         float(inst.box_px[2] / 32), float(inst.box_px[3] / 32)});
    batch.push_back(q);
  }
  auto store = std::make_shared<ParameterStore>(3);
  STPosePipeline trainer(test::device(), store, c, true);
  std::vector<float> losses;
  for (int s = 0; s < 16; ++s) losses.push_back(trainer.run(batch));
  for (float l : losses) ASSERT_TRUE(std::isfinite(l));
  const double first = (losses[0] + losses[1]) / 2, last = (losses[14] + losses[15]) / 2;
  EXPECT_LT(last, 0.7 * first) << "first " << first << " last " << last;
}

}  // namespace
}  // namespace vkp
