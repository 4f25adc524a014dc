// The event-camera pose transformer: output shapes of tiny configs (both heads), the Euler convention by
// hand, and a short training run on a tiny made-up sequence whose loss falls.
#include "models/event_pose_transformer.h"

#include <gtest/gtest.h>

#include <cmath>

#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/relocalization/event_pose.h"

namespace vkp {
namespace {

EventPoseTransformerConfig tiny_config() {
  EventPoseTransformerConfig c = EventPoseTransformerConfig::demo();
  c.backbone.stop_after = ResNet50Stage::Layer3;
  c.d_model = 8;
  c.nhead = 2;
  c.dim_feedforward = 16;
  c.layers = 1;
  c.image_size = 32;
  return c;
}

TEST(EventPoseTransformer, OutputShapesOfBothHeads) {
  for (RotationHead head : {RotationHead::Euler, RotationHead::Quaternion}) {
    Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
    g.training = false;
    EventPoseTransformerConfig c = tiny_config();
    c.rotation = head;
    EventPoseOutputs out =
        build_event_pose_transformer(g, g.constant("image", {2, 3, 32, 32}, test::random_floats(2 * 3 * 32 * 32, 3)), c);
    EXPECT_EQ(out.features.shape(), (Shape{2, 1024 / 4, 2, 2}));  // layer3 of the quarter-width demo: stride 16
    EXPECT_EQ(out.tokens.shape(), (Shape{2, 4, 8}));
    EXPECT_EQ(out.pooled.shape(), (Shape{2, 64}));
    EXPECT_EQ(out.pose.shape(), (Shape{2, head == RotationHead::Euler ? 6 : 7}));
    g.retain(out.pose);
    CompiledStep step = g.compile();
    step.run();
    for (float v : step.read(out.pose)) EXPECT_TRUE(std::isfinite(v));
  }
}

TEST(EventPoseTransformer, EulerAnglesByHand) {
  // 90 degrees about z: R = Rz(pi/2), so (x, y, z) = (0, 0, pi/2).
  Eigen::Vector3d e = euler_xyz_from_quaternion(Eigen::Quaterniond(std::cos(M_PI / 4), 0, 0, std::sin(M_PI / 4)));
  EXPECT_NEAR((e - Eigen::Vector3d(0, 0, M_PI / 2)).norm(), 0, 1e-12);
  // 0.3 rad about x then 0.2 about y then -0.5 about z (R = Rz Ry Rx) comes back.
  Eigen::Quaterniond q = quaternion_from_euler_xyz({0.3, 0.2, -0.5});
  Eigen::Matrix3d Rx, Ry, Rz;
  Rx << 1, 0, 0, 0, std::cos(0.3), -std::sin(0.3), 0, std::sin(0.3), std::cos(0.3);
  Ry << std::cos(0.2), 0, std::sin(0.2), 0, 1, 0, -std::sin(0.2), 0, std::cos(0.2);
  Rz << std::cos(-0.5), -std::sin(-0.5), 0, std::sin(-0.5), std::cos(-0.5), 0, 0, 0, 1;
  EXPECT_LT((q.toRotationMatrix() - Rz * Ry * Rx).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR((euler_xyz_from_quaternion(q) - Eigen::Vector3d(0.3, 0.2, -0.5)).norm(), 0, 1e-12);
}

TEST(EventPoseTransformer, ShortTrainingRunLossFalls) {
  // Nine 32x32 "event images": a bright square whose position follows the pose (one is the validation sample).
  EventPoseSamples s;
  s.size = 32;
  for (int i = 0; i < 9; ++i) {
    std::vector<uint8_t> img(32 * 32, 128);
    const int x0 = 2 + 3 * i, y0 = 20 - 2 * i;
    for (int y = y0; y < y0 + 6; ++y)
      for (int x = x0; x < x0 + 6; ++x) img[size_t(y * 32 + x)] = 255;
    s.images.insert(s.images.end(), img.begin(), img.end());
    CameraPoseLabel l;
    l.position_m = Eigen::Vector3d(0.1 * i, -0.05 * i, 0.02 * i * i);
    l.q = quaternion_from_euler_xyz({0.05 * i, -0.03 * i, 0.1 * i});
    s.labels.push_back(l);
    s.t_s.push_back(0.01 * i);
  }
  EventPoseTransformerConfig c = tiny_config();
  c.batch = 8;  // the whole training set each step: the loss curve is not shuffling noise
  c.epochs = 30;
  // The L2-normalized bilinear pool feeds the head unit-norm vectors: at the paper's 1e-4 its weights need far more
  // steps than a test affords to reach targets of unit spread.
  c.lr = 5e-3;
  c.plateau_patience = 100;  // a constant rate: the single validation sample should not decide the test
  std::vector<size_t> train = {0, 1, 2, 3, 4, 5, 6, 7, 8}, test = {4};
  EventPoseTrainResult r = train_event_pose(test::device(), c, s, train, test);
  ASSERT_EQ(r.epochs.size(), 30u);
  EXPECT_EQ(r.train_samples, 8u);
  EXPECT_EQ(r.steps_per_epoch, 1);
  const double first = r.epochs[0].train_loss;
  double last = first;
  for (size_t e = r.epochs.size() - 3; e < r.epochs.size(); ++e) last = std::min(last, r.epochs[e].train_loss);
  EXPECT_LT(last, 0.3 * first) << "first epoch " << first << ", best of the last three " << last;
  // The test set is predicted with the weights of the epoch of lowest validation loss.
  size_t best = 0;
  for (size_t e = 1; e < r.epochs.size(); ++e)
    if (r.epochs[e].val_loss < r.epochs[best].val_loss) best = e;
  EXPECT_EQ(r.best_epoch, r.epochs[best].epoch);
  ASSERT_EQ(r.predictions.size(), 1u);
  EXPECT_TRUE(std::isfinite(r.predictions[0].position_m.norm()));
}

}  // namespace
}  // namespace vkp
