// The BOP pose trainers (PoseLecTr, STPose) end to end on a small synthetic BOP set: items, epochs, the results files
// `vkpose eval bop` reads, and the two baselines they print the model against; and the box translation code the
// box prior and PoseLecTr's targets use.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "data/bop.h"
#include "data/synth.h"
#include "test_support.h"
#include "trainers/bop_pose_common.h"
#include "trainers/poselectr_train.h"
#include "trainers/stpose_train.h"

namespace vkp {
namespace {

TEST(BoxTranslationCode, InvertsAndScalesWithTheBox) {
  Eigen::Matrix3d K;
  K << 572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1;
  const Eigen::Vector3d t(0.061, -0.043, 0.812);
  const Eigen::Vector2d c(371.5, 210.25);
  const double s = 97.0, d = 0.154;
  const Eigen::Vector3d code = box_translation_code(t, K, c, s, d);
  EXPECT_LT((translation_from_box_code(code, K, c, s, d) - t).norm(), 1e-12);
  // The projected centre relative to the box, in box sides; depth times side over fx times diameter.
  const double ox = 572.4 * 0.061 / 0.812 + 325.3, oy = 573.6 * -0.043 / 0.812 + 242.0;
  EXPECT_NEAR(code.x(), (ox - c.x()) / s, 1e-12);
  EXPECT_NEAR(code.y(), (oy - c.y()) / s, 1e-12);
  EXPECT_NEAR(code.z(), 0.812 * s / (572.4 * d), 1e-12);
  // The same object twice as far looks half as big: half the box side, the same code's depth component.
  const Eigen::Vector3d far = box_translation_code(2 * t, K, c, s / 2, d);
  EXPECT_NEAR(far.z(), code.z(), 1e-12);
}

// One small synthetic BOP set for the trainer tests: 2 objects, 6 images per split.
class BopPoseTrain : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (std::filesystem::temp_directory_path() / fmt::format("vkpose_bop_pose_train_{}", ::getpid())).string();
    std::filesystem::remove_all(root_);
    synth::BopSynthConfig data;
    data.seed = 3;
    data.width = 160, data.height = 120;
    data.obj_ids = {1, 6};
    data.images_per_scene = 6;
    data.objects_per_image = 2;
    data.occlusion_probability = 0.0;
    data.max_rotation_deg = 30;
    synth::generate_bop(root_ + "/bop", data, test::device());
  }
  static void TearDownTestSuite() { std::filesystem::remove_all(root_); }

  // The box prior places each object's mean translation code in the instance's own box: with depths spread over
  // 450-1000 mm, that pins the translation down far better than the mean-pose baseline's one mean translation. Its
  // rotations are the same chordal means, so the rotation errors agree.
  static void expect_box_prior_beats_mean_translation(const BopPoseEpochReport& prior,
                                                      const metrics::PoseReport& mean_pose) {
    ASSERT_TRUE(std::isfinite(mean_pose.all.translation_m.median));
    EXPECT_LT(prior.translation_error_m_median, 0.5 * mean_pose.all.translation_m.median);
    EXPECT_NEAR(prior.rotation_error_deg_median, mean_pose.all.rotation_deg.median, 1e-9);
  }

  static std::string root_;
};
std::string BopPoseTrain::root_;

TEST_F(BopPoseTrain, PoseLecTrTrainsScoresAndPrintsBothBaselines) {
  PoseLecTrTrainOptions o;
  o.data = root_ + "/bop";
  o.model = PoseLecTrConfig::tiny();
  o.model.epochs = 2;
  o.steps_per_epoch = 2;
  o.out_dir = root_ + "/poselectr";
  const PoseLecTrTrainResult r = train_poselectr(test::device(), o);

  // 6 images x 2 objects per split, less any instance under 10% visible.
  EXPECT_GT(r.train_items, 6u);
  EXPECT_LE(r.train_items, 12u);
  EXPECT_GT(r.test_items, 6u);
  ASSERT_EQ(r.epochs.size(), 2u);
  EXPECT_EQ(r.losses.size(), 4u);
  ASSERT_GE(r.best_epoch, 1);
  EXPECT_EQ(r.estimates.size(), r.test_items);
  EXPECT_EQ(bop::read_results_csv(o.out_dir + "/poselectr_results.csv").size(), r.test_items);
  EXPECT_EQ(bop::read_results_csv(o.out_dir + "/mean_pose_results.csv").size(), r.test_items);
  expect_box_prior_beats_mean_translation(r.box_prior, r.baseline_report);
}

TEST_F(BopPoseTrain, STPoseTrainsScoresAndPrintsBothBaselines) {
  STPoseTrainOptions o;
  o.data = root_ + "/bop";
  o.model = STPoseConfig::tiny();
  o.model.image_height = o.model.image_width = 64;  // layer4 at 2 x 2: BatchNorm needs more than one value
  o.model.epochs = 1;
  o.steps_per_epoch = 2;
  o.out_dir = root_ + "/stpose";
  const STPoseTrainResult r = train_stpose(test::device(), o);

  EXPECT_EQ(r.train_images, 6u);
  EXPECT_EQ(r.test_images, 6u);
  EXPECT_GT(r.test_instances, 6u);
  ASSERT_EQ(r.epochs.size(), 1u);
  EXPECT_EQ(r.losses.size(), 2u);
  EXPECT_EQ(r.best_epoch, 1);
  EXPECT_EQ(r.estimates.size(), r.test_instances);
  expect_box_prior_beats_mean_translation(r.box_prior, r.baseline_report);
}

}  // namespace
}  // namespace vkp
