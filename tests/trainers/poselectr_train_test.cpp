// train_poselectr end to end on a small synthetic BOP set: crops, epochs, the results files `vkpose eval bop` reads,
// and the two baselines it prints the model against.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "data/bop.h"
#include "data/synth.h"
#include "test_support.h"
#include "trainers/poselectr_train.h"

namespace vkp {
namespace {

class PoseLecTrTrain : public test::TempDirTest {};

TEST_F(PoseLecTrTrain, TrainsScoresAndPrintsBothBaselines) {
  synth::BopSynthConfig data;
  data.seed = 3;
  data.width = 160, data.height = 120;
  data.obj_ids = {1, 6};
  data.scenes_per_split = 1;
  data.images_per_scene = 6;
  data.objects_per_image = 2;
  data.occlusion_probability = 0.0;
  data.max_rotation_deg = 30;
  synth::generate_bop(path("bop"), data, test::device());

  PoseLecTrTrainOptions o;
  o.data = path("bop");
  o.model = PoseLecTrConfig::tiny();
  o.model.epochs = 2;
  o.steps_per_epoch = 2;
  o.out_dir = path("out");
  const PoseLecTrTrainResult r = train_poselectr(test::device(), o);

  // 6 images x 2 objects per split, less any instance under 10% visible.
  EXPECT_GT(r.train_items, 6u);
  EXPECT_LE(r.train_items, 12u);
  EXPECT_GT(r.test_items, 6u);
  ASSERT_EQ(r.epochs.size(), 2u);
  EXPECT_EQ(r.losses.size(), 4u);
  ASSERT_GE(r.best_epoch, 1);
  EXPECT_EQ(r.estimates.size(), r.test_items);
  EXPECT_EQ(bop::read_results_csv(path("out/poselectr_results.csv")).size(), r.test_items);
  EXPECT_EQ(bop::read_results_csv(path("out/mean_pose_results.csv")).size(), r.test_items);

  // The box prior places each object's mean translation code in the crop's own box: with depths spread over
  // 450-1000 mm, that pins the translation down far better than the mean-pose baseline's one mean translation. Its
  // rotation is the same chordal mean rotation, so the rotation errors agree.
  const double mean_pose_translation = r.baseline_report.all.translation_m.median;
  ASSERT_TRUE(std::isfinite(mean_pose_translation));
  EXPECT_LT(r.box_prior.translation_error_m_median, 0.5 * mean_pose_translation);
  EXPECT_NEAR(r.box_prior.rotation_error_deg_median, r.baseline_report.all.rotation_deg.median, 1e-9);
}

}  // namespace
}  // namespace vkp
