// The camera-pose CNN (VGG19 + LSA): the regressor's shapes, a short training run on a tiny made-up dataset, and the
// scoring helpers. The LSA fit is tested in lsa_test.cpp.
#include "models/camera_pose_cnn.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "render/image_io.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/io/checkpoint.h"
#include "trainers/relocalization/camera_pose.h"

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

// VGG19 fine-tuning before fc7 (the demo's departure): images of a bright square whose colour is the camera's x
// and its rotation about z, and whose size is its y (the place is random); a tiny VGG19 at 32x32, where five
// max-pools leave one cell, so what it can read is what survives global pooling.
class CameraPoseVgg19 : public test::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    Rng rng(3, "camera_pose.vgg_images");
    for (int i = 0; i < 32; ++i) {
      const double a = rng.uniform(-1, 1), b = rng.uniform(-1, 1);
      RgbImage im{41, 37, std::vector<uint8_t>(41 * 37 * 3, 20)};
      const int side = int(std::lround(13 + 9 * b));
      const int x0 = int(rng.below(uint64_t(41 - side))), y0 = int(rng.below(uint64_t(37 - side)));
      for (int y = y0; y < y0 + side; ++y)
        for (int x = x0; x < x0 + side; ++x) {
          uint8_t* p = &im.rgb[size_t((y * 41 + x) * 3)];
          p[0] = uint8_t(std::lround(127 + 120 * a));
          p[1] = 230;
          p[2] = uint8_t(std::lround(127 - 120 * a));
        }
      paths.push_back(path(fmt::format("{:02}.png", i)));
      write_png(paths.back(), im);
      CameraPoseLabel l;
      l.position_m = Eigen::Vector3d(2 * a, 3 * b, 0.5);
      l.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * a, Eigen::Vector3d::UnitZ()));
      labels.push_back(l);
    }
    config.vgg.width_divisor = 16;
    config.vgg.classifier_width = 32;
    config.vgg.dropout = 0.1f;
    config.image_size = 32;
    config.feature_batch = 8;
    config.vgg_finetune = {.epochs = 0, .lr = 1e-3, .batch = 8};
  }
  std::vector<std::string> paths;
  std::vector<CameraPoseLabel> labels;
  CameraPoseCnnConfig config;
};

TEST_F(CameraPoseVgg19, WeightsFromAFileAreLoadedWithOrWithoutTheFineTuningHead) {
  config.seed = 7;
  auto saved = prepare_vgg19(test::device(), config, paths, labels, "");
  save_parameters(*saved, path("vgg.safetensors"));
  config.seed = 1;
  auto loaded = prepare_vgg19(test::device(), config, paths, labels, path("vgg.safetensors"));
  const int conv0 = loaded->find("features.0.weight");
  ASSERT_GE(conv0, 0);
  EXPECT_EQ(loaded->read_values(conv0), saved->read_values(saved->find("features.0.weight")));
  EXPECT_NE(loaded->read_values(conv0), loaded->initial_values(conv0));  // seed 1 would have drawn others
  // Fine-tuning starts from the file: its head is not there and is not asked for.
  config.vgg_finetune.epochs = 1;
  auto tuned = prepare_vgg19(test::device(), config, paths, labels, path("vgg.safetensors"));
  EXPECT_GE(tuned->find("pose_head.weight"), 0);
  // Weights of another width are refused, naming the file.
  config.vgg.width_divisor = 8;
  test::expect_error([&] { prepare_vgg19(test::device(), config, paths, labels, path("vgg.safetensors")); },
                     {"vgg.safetensors", "do not match"});
}

// VGG19 without BatchNorm trains from scratch only after a plateau at the targets' mean (PyTorch does the same on
// these images); a quarter width and 60 epochs get past it. Passing means the loss ends well under what predicting
// the mean pose gives, so the gradients reach the convolutions and fc7 reads the pose.
TEST_F(CameraPoseVgg19, FineTuningOnTheTrainingPosesLowersItsLossBelowTheMeanPose) {
  config.vgg.width_divisor = 4;
  config.vgg.classifier_width = 128;
  config.vgg_finetune = {.epochs = 60, .lr = 3e-4, .batch = 8};
  std::vector<VggFinetuneEpoch> epochs;
  auto vgg = prepare_vgg19(test::device(), config, paths, labels, "",
                           [&](const VggFinetuneEpoch& e) { epochs.push_back(e); });
  ASSERT_EQ(epochs.size(), size_t(config.vgg_finetune.epochs));
  // Predicting the mean: the 7 targets' variance, averaged. x and y are standardized (1 each), z is constant, and
  // the quaternion (cos(r/2), 0, 0, sin(r/2)) varies with the rotation r about z.
  double w_mean = 0, z_mean = 0, w_sq = 0, z_sq = 0;
  for (const auto& l : labels) {
    const Eigen::Quaterniond q = l.q.w() < 0 ? Eigen::Quaterniond(-l.q.coeffs()) : l.q;
    w_mean += q.w(), z_mean += q.z(), w_sq += q.w() * q.w(), z_sq += q.z() * q.z();
  }
  const double n = double(labels.size());
  const double mean_floor =
      (2.0 + (w_sq / n - std::pow(w_mean / n, 2)) + (z_sq / n - std::pow(z_mean / n, 2))) / 7.0;
  const size_t e = epochs.size();
  const double last = (epochs[e - 1].loss + epochs[e - 2].loss + epochs[e - 3].loss) / 3;
  EXPECT_LT(last, 0.75 * mean_floor) << "predicting the mean: " << mean_floor << ", last three epochs " << last;
  std::vector<float> fc7 = extract_vgg19_fc7(test::device(), config, vgg, paths);
  ASSERT_EQ(fc7.size(), paths.size() * 128);
  for (float v : fc7) ASSERT_TRUE(std::isfinite(v));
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
  EXPECT_NEAR(e.rmse_translation_m(), std::sqrt(5.0), 1e-9);  // both poses are sqrt(5) m from the mean
  EXPECT_NEAR(e.rmse_rotation_deg(), 45.0, 1e-6);
}

}  // namespace
}  // namespace vkp
