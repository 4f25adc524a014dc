// The held-out protocol of the two relocalization trainers: the camera-pose regressors score a validation split
// every epoch and ask for the test features once, after the last; the event-pose transformer selects its epoch on
// chunks of consecutive training samples and reads the test samples only for its final predictions; and both
// beat the mean training pose on held-out data.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>
#include <tuple>

#include "runtime/random.h"
#include "test_support.h"
#include "trainers/relocalization/camera_pose.h"
#include "trainers/relocalization/event_pose.h"

namespace vkp::test {
namespace {

// Rows whose poses are smooth functions of a 2-D latent, and features a fixed random linear lift of it plus a few
// squares (as tests/models/camera_pose_cnn_test.cpp's training run).
struct LatentRows {
  std::vector<float> features;
  std::vector<CameraPoseLabel> labels;
};

LatentRows latent_rows(int64_t n, int64_t dim, const std::vector<double>& lift, Rng& rng) {
  LatentRows out;
  for (int64_t i = 0; i < n; ++i) {
    const double a = rng.uniform(-1, 1), b = rng.uniform(-1, 1);
    const double basis[4] = {a, b, a * a, a * b};
    for (int64_t j = 0; j < dim; ++j) {
      double v = 0;
      for (int q = 0; q < 4; ++q) v += lift[size_t(j * 4 + q)] * basis[q];
      out.features.push_back(float(v));
    }
    CameraPoseLabel l;
    l.position_m = Eigen::Vector3d(2 * a, 3 * b, a * b);
    l.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.6 * a, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(0.4 * b, Eigen::Vector3d::UnitX()));
    out.labels.push_back(l);
  }
  return out;
}

// The test features are asked for once, after the last epoch (the provider is the only way to them), each epoch
// scores the validation rows, and on rows it never trained on the model's median errors are below a quarter of the
// mean pose's (measured: 0.068 (translation) and 0.11 (rotation) of them on validation, 0.073 and 0.11 on test).
TEST(CameraPoseProtocol, ScoresValidationEachEpochAndAsksForTheTestFeaturesOnceAfterTheLast) {
  const int64_t dim = 24;
  Rng rng(5, "camera_pose.protocol");
  std::vector<double> lift(size_t(dim * 4));
  for (double& w : lift) w = rng.normal();
  const LatentRows train = latent_rows(96, dim, lift, rng), val = latent_rows(32, dim, lift, rng),
                   test = latent_rows(32, dim, lift, rng);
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
  int epochs_seen = 0, asked = 0, asked_after = -1;
  const CameraPoseTrainResult r = train_camera_pose(
      device(), c, train.features, dim, train.labels, {val.features, val.labels},
      [&] {
        ++asked;
        asked_after = epochs_seen;
        return test.features;
      },
      "", [&](const CameraPoseEpoch&) { ++epochs_seen; });
  EXPECT_EQ(asked, 1);
  EXPECT_EQ(asked_after, 40);
  ASSERT_EQ(r.epochs.size(), 40u);
  for (const CameraPoseEpoch& e : r.epochs)
    EXPECT_TRUE(std::isfinite(e.val_rotation_loss) && std::isfinite(e.val_translation_loss)) << "epoch " << e.epoch;
  EXPECT_LT(r.epochs.back().val_translation_loss, 0.3 * r.epochs.front().val_translation_loss);
  ASSERT_EQ(r.val_predictions.size(), 32u);
  ASSERT_EQ(r.predictions.size(), 32u);
  const std::vector<CameraPoseLabel> mean(32, mean_pose(train.labels));
  for (const auto& [what, truth, predicted] :
       {std::tuple{"validation", &val.labels, &r.val_predictions}, std::tuple{"test", &test.labels, &r.predictions}}) {
    const RelocalizationErrors model = relocalization_errors(*truth, *predicted),
                               base = relocalization_errors(*truth, mean);
    EXPECT_LT(model.median_translation_m(), 0.25 * base.median_translation_m()) << what;
    EXPECT_LT(model.median_rotation_deg(), 0.25 * base.median_rotation_deg()) << what;
  }
}

// A 40-sample "sequence": a bright square on a grey 32x32 image, moving along a loop as the pose does.
EventPoseSamples loop_sequence() {
  EventPoseSamples s;
  s.size = 32;
  for (int i = 0; i < 40; ++i) {
    const double phase = 2 * M_PI * i / 40;
    std::vector<uint8_t> img(32 * 32, 128);
    const int x0 = 13 + int(std::lround(10 * std::cos(phase))), y0 = 13 + int(std::lround(10 * std::sin(phase)));
    for (int y = y0; y < y0 + 6; ++y)
      for (int x = x0; x < x0 + 6; ++x) img[size_t(y * 32 + x)] = 255;
    s.images.insert(s.images.end(), img.begin(), img.end());
    CameraPoseLabel l;
    l.position_m = Eigen::Vector3d(std::cos(phase), std::sin(phase), 0.1 * std::cos(2 * phase));
    l.q = quaternion_from_euler_xyz({0.1 * std::sin(phase), 0.05 * std::cos(phase), phase / 4});
    s.labels.push_back(l);
    s.t_s.push_back(0.01 * i);
  }
  return s;
}

EventPoseTransformerConfig tiny_event_config() {
  EventPoseTransformerConfig c = EventPoseTransformerConfig::demo();
  c.backbone.stop_after = ResNet50Stage::Layer3;
  c.d_model = 8;
  c.nhead = 2;
  c.dim_feedforward = 16;
  c.layers = 1;
  c.image_size = 32;
  c.batch = 8;
  c.epochs = 40;
  c.lr = 5e-3;  // tests/models/event_pose_transformer_test.cpp: the paper's 1e-4 needs far more steps
  c.plateau_patience = 100;
  return c;
}

// The validation samples are chunks of consecutive training samples, disjoint from those trained on; and with every
// test image replaced by noise and every test pose by NaN, the run is the same bit for bit up to its test
// predictions (each epoch's losses, the selected epoch, its validation predictions): the test samples are read only
// for the final predictions.
TEST(EventPoseProtocol, SelectsOnChunksOfTheTrainingSamplesAndReadsTheTestOnlyAtTheEnd) {
  const EventPoseSamples clean = loop_sequence();
  std::vector<size_t> train, test;  // every 4th sample tests: the test samples are the training ones' neighbours
  for (size_t i = 0; i < 40; ++i) (i % 4 == 3 ? test : train).push_back(i);
  const EventPoseTransformerConfig c = tiny_event_config();
  const ValidationCarve carve{.fraction = 0.2, .chunk = 3};
  const EventPoseTrainResult a = train_event_pose(device(), c, clean, train, test, {}, carve);

  // 30 training samples in chunks of 3: 2 chunks validate, each 3 consecutive entries of the training list.
  ASSERT_EQ(a.val.size(), 6u);
  EXPECT_EQ(a.train.size(), 24u);
  std::set<size_t> trained(a.train.begin(), a.train.end());
  for (size_t v : a.val) EXPECT_EQ(trained.count(v), 0u) << "sample " << v;
  for (size_t k : {size_t(0), size_t(3)}) {
    const auto first = std::find(train.begin(), train.end(), a.val[k]);
    ASSERT_NE(first, train.end());
    EXPECT_EQ(*(first + 1), a.val[k + 1]);
    EXPECT_EQ(*(first + 2), a.val[k + 2]);
  }

  EventPoseSamples poisoned = clean;
  Rng noise(9, "poison");
  const size_t pixels = 32 * 32;
  for (size_t i : test) {
    for (size_t p = 0; p < pixels; ++p) poisoned.images[i * pixels + p] = uint8_t(noise.below(256));
    poisoned.labels[i].position_m = Eigen::Vector3d::Constant(std::nan(""));
  }
  const EventPoseTrainResult b = train_event_pose(device(), c, poisoned, train, test, {}, carve);
  ASSERT_EQ(a.epochs.size(), b.epochs.size());
  for (size_t e = 0; e < a.epochs.size(); ++e) {
    EXPECT_EQ(std::memcmp(&a.epochs[e].train_loss, &b.epochs[e].train_loss, sizeof(double)), 0) << "epoch " << e + 1;
    EXPECT_EQ(std::memcmp(&a.epochs[e].val_loss, &b.epochs[e].val_loss, sizeof(double)), 0) << "epoch " << e + 1;
  }
  EXPECT_EQ(a.best_epoch, b.best_epoch);
  ASSERT_EQ(a.val_predictions.size(), b.val_predictions.size());
  for (size_t k = 0; k < a.val_predictions.size(); ++k)
    EXPECT_EQ(a.val_predictions[k].position_m, b.val_predictions[k].position_m) << "validation sample " << k;
  double moved = 0;
  for (size_t k = 0; k < test.size(); ++k) moved += (a.predictions[k].position_m - b.predictions[k].position_m).norm();
  EXPECT_GT(moved, 0.0) << "the noise reached the test predictions";

  // Learning: on the test samples the selected weights' median translation error is below half the mean pose's
  // (measured: 0.17 of it; rotation 0.12).
  std::vector<CameraPoseLabel> truth, trained_labels;
  for (size_t i : test) truth.push_back(clean.labels[i]);
  for (size_t i : a.train) trained_labels.push_back(clean.labels[i]);
  const RelocalizationErrors model = relocalization_errors(truth, a.predictions);
  const RelocalizationErrors base =
      relocalization_errors(truth, std::vector<CameraPoseLabel>(truth.size(), mean_pose(trained_labels)));
  EXPECT_LT(model.median_translation_m(), 0.5 * base.median_translation_m())
      << "model " << model.median_translation_m() << " m, mean pose " << base.median_translation_m() << " m";
}

}  // namespace
}  // namespace vkp::test
