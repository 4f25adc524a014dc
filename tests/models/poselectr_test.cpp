// PoseLecTr: output shapes of every ablation variant, the 6D rotation decoding, and a short training
// run whose loss falls. The Legendre / Chebyshev recursions against the Laplacian's eigen-decomposition and the
// gradients through the feature-dependent adjacency are tested in tests/ops/graph_test.cpp
// (LegendreRecursionMatchesEigenDecomposition and its neighbours), not repeated here.
#include "models/poselectr.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numeric>

#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "test_support.h"
#include "trainers/bop_pose/poselectr.h"

namespace vkp {
namespace {

struct ShapeCase {
  PoseLecTrVariant variant;
  int frames;
  std::vector<int64_t> section_lengths;  // tokens seen by each encoder section
};

// Tiny config: 32x32 input -> 2x2 layer3 nodes per frame; distillation halves (ceil) the sequence.
void check_shapes(const ShapeCase& sc) {
  PoseLecTrConfig c = PoseLecTrConfig::tiny();
  c.apply(sc.variant);
  c.frames = sc.frames;
  const int64_t batch = 2;
  Graph g(test::device(), Graph::Mode::Eager);
  Tensor frames = g.input("frames", {batch * sc.frames, 3, 32, 32});
  g.write(frames, test::random_floats(size_t(frames.numel()), 11));
  PoseLecTrOutputs out = build_poselectr(g, frames, c);
  const char* name = poselectr_variant_name(sc.variant);
  EXPECT_EQ(out.rotation6d.shape(), (Shape{batch, 6})) << name;
  EXPECT_EQ(out.translation.shape(), (Shape{batch, 3})) << name;
  EXPECT_EQ(out.embedding.shape(), (Shape{batch * sc.frames, 4, c.embed_dim})) << name;
  EXPECT_EQ(out.section_lengths, sc.section_lengths) << name;
  const int64_t merged = std::accumulate(sc.section_lengths.begin(), sc.section_lengths.end(), int64_t(0));
  EXPECT_EQ(out.encoder_memory.shape(), (Shape{batch, merged, c.bypass_dim})) << name;
  for (float v : g.read(out.rotation6d)) ASSERT_TRUE(std::isfinite(v)) << name;
  for (float v : g.read(out.translation)) ASSERT_TRUE(std::isfinite(v)) << name;
}

TEST(PoseLecTr, OutputShapesLegendre) { check_shapes({PoseLecTrVariant::Legendre, 1, {4, 2}}); }
TEST(PoseLecTr, OutputShapesChebyshev) { check_shapes({PoseLecTrVariant::Chebyshev, 1, {4, 2}}); }
TEST(PoseLecTr, OutputShapesNoAttention) { check_shapes({PoseLecTrVariant::NoAttention, 1, {4, 2}}); }
TEST(PoseLecTr, OutputShapesNoDistillation) { check_shapes({PoseLecTrVariant::NoDistillation, 1, {4, 4}}); }
TEST(PoseLecTr, OutputShapesTwoFrames) { check_shapes({PoseLecTrVariant::Legendre, 2, {8, 4}}); }

TEST(PoseLecTr, VariantFlagsAndNames) {
  for (auto v : {PoseLecTrVariant::Legendre, PoseLecTrVariant::Chebyshev, PoseLecTrVariant::NoAttention,
                 PoseLecTrVariant::NoDistillation})
    EXPECT_EQ(parse_poselectr_variant(poselectr_variant_name(v)), v);
  EXPECT_FALSE(parse_poselectr_variant("legendr").has_value());
  PoseLecTrConfig c;
  EXPECT_DOUBLE_EQ(c.lr, 1e-4);  // sec. 4.3
  EXPECT_EQ(c.epochs, 8);
  EXPECT_EQ(c.batch, 32);
  c.apply(PoseLecTrVariant::Chebyshev);
  EXPECT_EQ(c.polynomial, GraphPolynomial::Chebyshev);
  c.apply(PoseLecTrVariant::NoAttention);
  EXPECT_FALSE(c.spatial_attention);
  EXPECT_EQ(c.polynomial, GraphPolynomial::Legendre);
  c.apply(PoseLecTrVariant::NoDistillation);
  EXPECT_TRUE(c.spatial_attention);
  EXPECT_FALSE(c.distillation_enabled);
}

TEST(PoseLecTr, WrongInputShapeNamesTheTensor) {
  Graph g(test::device(), Graph::Mode::Eager);
  Tensor frames = g.input("frames", {2, 3, 48, 32});
  test::expect_error([&] { build_poselectr(g, frames, PoseLecTrConfig::tiny()); }, {"poselectr", "frames", "32"});
}

// The 6D decoding recovers a rotation from its first two columns, and Gram-Schmidt-orthogonalizes a perturbed pair.
TEST(PoseLecTr, Rotation6dRoundTrip) {
  for (int k = 0; k < 5; ++k) {
    Eigen::Matrix3d R = Eigen::AngleAxisd(0.3 + 1.1 * k, Eigen::Vector3d(1, -2 + k, 0.5).normalized()).toRotationMatrix();
    float r6[6];
    for (int i = 0; i < 3; ++i) r6[i] = float(2.0 * R(i, 0)), r6[3 + i] = float(R(i, 1) + 0.3 * R(i, 0));
    Eigen::Matrix3d got = rotation_from_6d(r6);
    EXPECT_LT((got - R).cwiseAbs().maxCoeff(), 1e-6) << "case " << k;
  }
}

// Four fixed examples, full batch: a few dozen Adam steps must fit them well below the initial loss.
TEST(PoseLecTr, ShortTrainingRunLossFalls) {
  PoseLecTrConfig c = PoseLecTrConfig::tiny();
  c.batch = 4;
  c.lr = 2e-3;
  std::vector<PoseLecTrExample> examples(4);
  for (size_t i = 0; i < examples.size(); ++i) {
    examples[i].image = test::random_floats(3 * 32 * 32, 100 + i);
    std::vector<float> t = test::random_floats(9, 200 + i);
    std::copy(t.begin(), t.end(), examples[i].target.begin());
  }
  std::vector<const PoseLecTrExample*> batch;
  for (const auto& e : examples) batch.push_back(&e);
  PoseLecTrPipeline pipeline(test::device(), std::make_shared<ParameterStore>(5), c, true);
  std::vector<float> losses;
  for (int s = 0; s < 40; ++s) losses.push_back(pipeline.run(batch));
  for (float l : losses) ASSERT_TRUE(std::isfinite(l));
  const float first = losses.front(), last = *std::min_element(losses.end() - 5, losses.end());
  EXPECT_LT(last, 0.3f * first) << "initial " << first << ", final " << losses.back();
  EXPECT_EQ(pipeline.predictions().size(), 4u * 9u);
}

}  // namespace
}  // namespace vkp
