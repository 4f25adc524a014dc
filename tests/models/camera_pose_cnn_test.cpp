// Paper 001's camera-pose CNN: the regressor's shapes, a short training run on a tiny made-up dataset, and the
// scoring helpers. The LSA fit is tested in lsa_test.cpp.
#include "models/camera_pose_cnn.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/camera_pose_train.h"

namespace vkp {
namespace {

TEST(CameraPoseCnn, OutputShapesAndParameterLayoutOfATinyConfig) {
  Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  g.training = false;
  PoseCnnConfig c{.filters = {4, 6, 5, 3}, .dense_hidden = 7, .outputs = 4, .prefix = "rotation."};
  Tensor out = build_pose_cnn(g, g.constant("lsa", {2, 22}, test::random_floats(44, 2)), c);
  EXPECT_EQ(out.shape(), (Shape{2, 4}));
  auto shape_of = [&](const std::string& name) { return g.parameters().entry(g.parameters().find(name)).shape; };
  EXPECT_EQ(shape_of("rotation.conv1.weight"), (Shape{4, 1, 3}));
  EXPECT_EQ(shape_of("rotation.conv2.weight"), (Shape{6, 4, 3}));
  EXPECT_EQ(shape_of("rotation.conv4.weight"), (Shape{3, 5, 3}));
  EXPECT_EQ(shape_of("rotation.dense.weight"), (Shape{7, 3 * 5}));  // 22 -> 11 -> 5 after two max-pools
  EXPECT_EQ(shape_of("rotation.out.weight"), (Shape{4, 7}));
  g.retain(out);
  CompiledStep step = g.compile();
  step.run();
  for (float v : step.read(out)) EXPECT_TRUE(std::isfinite(v));
}

// Poses are smooth functions of a 2-D latent; features are a fixed random linear lift of it plus a few
// squares. Both regressors should fit the training set well within a few hundred steps.
TEST(CameraPoseCnn, ShortTrainingRunLossFallsAndBeatsTheMeanPose) {
  const int64_t n = 64, dim = 24;
  Rng rng(5, "camera_pose.tiny");
  std::vector<double> lift(size_t(dim * 4));
  for (double& w : lift) w = rng.normal();
  std::vector<float> features(size_t(n * dim));
  std::vector<CameraPoseLabel> labels(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const double a = rng.uniform(-1, 1), b = rng.uniform(-1, 1);
    const double basis[4] = {a, b, a * a, a * b};
    for (int64_t j = 0; j < dim; ++j) {
      double v = 0;
      for (int q = 0; q < 4; ++q) v += lift[size_t(j * 4 + q)] * basis[q];
      features[size_t(i * dim + j)] = float(v);
    }
    labels[size_t(i)].position_m = Eigen::Vector3d(2 * a, 3 * b, a * b);
    labels[size_t(i)].q = Eigen::Quaterniond(Eigen::AngleAxisd(0.6 * a, Eigen::Vector3d::UnitZ()) *
                                             Eigen::AngleAxisd(0.4 * b, Eigen::Vector3d::UnitX()));
  }
  CameraPoseCnnConfig c;
  c.lsa.components = 8;
  for (PoseCnnConfig* head : {&c.rotation, &c.translation}) {
    head->filters = {8, 8, 8, 8};
    head->dense_hidden = 16;
    head->dropout = 0.0f;
  }
  c.batch = 16;
  c.epochs = 40;
  c.lr = 3e-3;
  CameraPoseTrainResult r = train_camera_pose(test::device(), c, features, dim, labels, features);
  ASSERT_EQ(r.epochs.size(), 40u);
  EXPECT_EQ(r.lsa.components, 8);
  EXPECT_LT(r.epochs.back().rotation_loss, 0.3 * r.epochs.front().rotation_loss);
  EXPECT_LT(r.epochs.back().translation_loss, 0.3 * r.epochs.front().translation_loss);
  ASSERT_EQ(r.predictions.size(), size_t(n));
  RelocalizationErrors model = relocalization_errors(labels, r.predictions);
  RelocalizationErrors mean = relocalization_errors(labels, std::vector<CameraPoseLabel>(size_t(n), mean_pose(labels)));
  EXPECT_LT(model.median_translation_m(), 0.5 * mean.median_translation_m());
  EXPECT_LT(model.median_rotation_deg(), 0.5 * mean.median_rotation_deg());
}

TEST(CameraPoseEval, MeanPoseAndErrorsByHand) {
  // Identity and 90 degrees about z: the chordal mean is 45 degrees about z; positions average.
  std::vector<CameraPoseLabel> poses(2);
  poses[0].position_m = {0, 0, 0};
  poses[1].position_m = {2, 4, 0};
  poses[1].q = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  poses[1].q.coeffs() *= -1;  // the same rotation on the other hemisphere
  CameraPoseLabel m = mean_pose(poses);
  EXPECT_NEAR((m.position_m - Eigen::Vector3d(1, 2, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR(std::abs(m.q.w()), std::cos(M_PI / 8), 1e-9);
  EXPECT_NEAR(std::abs(m.q.z()), std::sin(M_PI / 8), 1e-9);

  RelocalizationErrors e = relocalization_errors(poses, {m, m});
  EXPECT_NEAR(e.translation_m[0], std::sqrt(5.0), 1e-9);
  EXPECT_NEAR(e.rotation_deg[0], 45.0, 1e-6);
  EXPECT_NEAR(e.rotation_deg[1], 45.0, 1e-6);
  EXPECT_NEAR(e.median_translation_m(), std::sqrt(5.0), 1e-9);
}

}  // namespace
}  // namespace vkp
