// The BOP pose trainers (PoseLecTr, STPose) end to end on a small synthetic BOP set: items, epochs, the results files
// `vkpose eval bop` reads, and the two baselines they print the model against; and the box translation code the
// box prior and PoseLecTr's targets use.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include "data/bop.h"
#include "data/synth.h"
#include "test_support.h"
#include "trainers/bop_pose/common.h"
#include "trainers/bop_pose/poselectr.h"
#include "trainers/bop_pose/stpose.h"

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

// A PoseLecTr item on a 200x150 image with a pattern (so crops of different boxes differ), its box around the
// object's projected centre.
PoseLecTrItem jitter_test_item(const Eigen::Vector3d& t, double side_px) {
  PoseLecTrItem item;
  auto rgb = std::make_shared<data::ImageU8>(200, 150, 3);
  for (int y = 0; y < 150; ++y)
    for (int x = 0; x < 200; ++x)
      for (int c = 0; c < 3; ++c) rgb->at(x, y, c) = uint8_t((x * (c + 1) + 3 * y * (2 - c)) % 256);
  item.rgb = rgb;
  item.K << 180.0, 0, 99.5, 0, 181.0, 74.5, 0, 0, 1;
  item.gt.R = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  item.gt.t_m = t;
  item.diameter_m = 0.12;
  item.crop_centre_px = {item.K(0, 0) * t.x() / t.z() + item.K(0, 2) + 1.5, item.K(1, 1) * t.y() / t.z() + item.K(1, 2)};
  item.crop_side_px = side_px;
  item.translation_code = box_translation_code(t, item.K, item.crop_centre_px, side_px, item.diameter_m);
  item.example.image = resample_planar(*rgb, item.crop_centre_px.x() - side_px / 2,
                                       item.crop_centre_px.y() - side_px / 2, side_px / 16, side_px / 16, 16, 16);
  return item;
}

TEST(STPoseTranslationTarget, BoxCodeIsTakenInTheQuerySquareAndDecodesToTheTranslation) {
  STPoseImage im;
  im.width_px = 320, im.height_px = 240;
  im.K << 286.2, 0, 161.3, 0, 287.1, 119.6, 0, 0, 1;
  STPoseInstance inst;
  inst.diameter_m = 0.137;
  inst.gt.t_m = {0.043, -0.027, 0.655};
  const double u = 286.2 * 0.043 / 0.655 + 161.3, v = 287.1 * -0.027 / 0.655 + 119.6;
  // Two query boxes (normalized cx, cy, w, h): one wider than tall, one moved and taller than wide.
  for (const std::array<float, 4> box : {std::array<float, 4>{0.58f, 0.41f, 0.19f, 0.15f},
                                         std::array<float, 4>{0.61f, 0.37f, 0.13f, 0.23f}}) {
    const double cx = box[0] * 320.0, cy = box[1] * 240.0;
    const double side = std::max(double(box[2]) * 320.0, double(box[3]) * 240.0);  // the larger side, in pixels
    const QuerySquare sq = query_square(box, im);
    EXPECT_NEAR(sq.centre_px.x(), cx, 1e-4);
    EXPECT_NEAR(sq.centre_px.y(), cy, 1e-4);
    EXPECT_NEAR(sq.side_px, side, 1e-4);
    const Eigen::Vector3d code = stpose_translation_target(STPoseTranslation::BoxCode, im, inst, box);
    EXPECT_NEAR(code.x(), (u - cx) / side, 1e-5);
    EXPECT_NEAR(code.y(), (v - cy) / side, 1e-5);
    EXPECT_NEAR(code.z(), 0.655 * side / (286.2 * 0.137), 1e-5);
    const Eigen::Vector3d back = stpose_translation_from_target(STPoseTranslation::BoxCode, code, im, inst, box);
    EXPECT_LT((back - inst.gt.t_m).norm(), 1e-9);
    // PoET's target is the translation itself, whatever the box.
    EXPECT_EQ(stpose_translation_target(STPoseTranslation::Metres, im, inst, box), inst.gt.t_m);
    EXPECT_EQ(stpose_translation_from_target(STPoseTranslation::Metres, code, im, inst, box), code);
  }
}

TEST(RayRotation, TakesTheOpticalAxisToThePixelsRay) {
  Eigen::Matrix3d K;
  K << 572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1;
  EXPECT_LT((ray_rotation(K, {325.3, 242.0}) - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  const Eigen::Vector2d pixel(611.0, 17.5);
  const Eigen::Matrix3d R = ray_rotation(K, pixel);
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  const Eigen::Vector3d z = R * Eigen::Vector3d::UnitZ();  // projects to the pixel
  EXPECT_NEAR(K(0, 0) * z.x() / z.z() + K(0, 2), pixel.x(), 1e-9);
  EXPECT_NEAR(K(1, 1) * z.y() / z.z() + K(1, 2), pixel.y(), 1e-9);
  // The smallest such rotation: its axis is perpendicular to the optical axis, its angle the ray's.
  const Eigen::AngleAxisd aa(R);
  EXPECT_NEAR(aa.axis().z(), 0.0, 1e-12);
  EXPECT_NEAR(aa.angle(), std::acos(z.normalized().z()), 1e-12);
}

TEST(PoseLecTrCropJitter, MovesTheBoxAndRecomputesTheTargetsFromIt) {
  const std::vector<PoseLecTrItem> items = {jitter_test_item({0.02, -0.01, 0.6}, 40.0),
                                            jitter_test_item({-0.03, 0.02, 0.9}, 28.0)};
  const double jitter = 0.1;
  for (bool allocentric : {true, false}) {
    SCOPED_TRACE(allocentric ? "allocentric" : "camera frame");
    const PoseLecTrTargets targets = PoseLecTrTargets::fit(items, allocentric, jitter, 7, 200);

    // jitter 0: the item's own crop and target.
    Rng none(3);
    const PoseLecTrExample same = jittered_example(items[0], 0.0, 16, targets, none);
    EXPECT_EQ(same.image, items[0].example.image);
    EXPECT_EQ(same.target, items[0].example.target);

    Rng rng(5), twin(5);  // `twin` draws the same boxes as jittered_example does
    double max_shift = 0, min_scale = 2, max_scale = 0;
    std::vector<double> z[9];
    for (int draw = 0; draw < 400; ++draw) {
      const PoseLecTrItem& item = items[size_t(draw % 2)];
      const PoseLecTrExample ex = jittered_example(item, jitter, 16, targets, rng);
      const CropBox box = jittered_box(item, jitter, twin);
      // The box stays within the jitter's bounds.
      const Eigen::Vector2d shift = (box.centre_px - item.crop_centre_px) / item.crop_side_px;
      EXPECT_LE(shift.cwiseAbs().maxCoeff(), jitter + 1e-12);
      max_shift = std::max(max_shift, shift.cwiseAbs().maxCoeff());
      min_scale = std::min(min_scale, box.side_px / item.crop_side_px);
      max_scale = std::max(max_scale, box.side_px / item.crop_side_px);
      // The crop is the moved box's, and the targets decode, in that box, to the item's own pose.
      ASSERT_EQ(ex.image, resample_planar(*item.rgb, box.centre_px.x() - box.side_px / 2,
                                          box.centre_px.y() - box.side_px / 2, box.side_px / 16, box.side_px / 16, 16,
                                          16));
      const metrics::Pose pose = targets.decode(ex.target.data(), item, box);
      EXPECT_LT((pose.t_m - item.gt.t_m).norm(), 1e-5 * item.gt.t_m.norm()) << "draw " << draw;
      EXPECT_LT((pose.R - item.gt.R).norm(), 1e-5) << "draw " << draw;
      for (int k = 0; k < 9; ++k) z[k].push_back(ex.target[size_t(k)]);
    }
    EXPECT_GT(max_shift, 0.09);  // the draws cover the range
    EXPECT_LT(min_scale, 0.92);
    EXPECT_GT(max_scale, 1.08);
    EXPECT_GE(min_scale, 0.9 - 1e-12);
    EXPECT_LE(max_scale, 1.1 + 1e-12);
    // The scale was fitted on jittered boxes (its own draws), so the trained translation targets are standardized;
    // so are the allocentric rotation's, which change with the box centre's ray.
    for (int k = allocentric ? 0 : 6; k < 9; ++k) {
      double mean = 0, sq = 0;
      for (double v : z[k]) mean += v / double(z[k].size());
      for (double v : z[k]) sq += (v - mean) * (v - mean) / double(z[k].size());
      EXPECT_NEAR(mean, 0.0, 0.15) << "target " << k;
      if (targets.std[k] > 1e-5) {
        EXPECT_NEAR(std::sqrt(sq), 1.0, 0.15) << "target " << k;
      }
    }
    // Without jitter the spread of the box centre's code is that of the two items' fixed boxes only: much smaller.
    const PoseLecTrTargets fixed = PoseLecTrTargets::fit(items, allocentric);
    EXPECT_LT(fixed.std[6], 0.5 * targets.std[6]);
  }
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

  // The tiny PoseLecTr on the set, `epochs` of `steps` steps.
  static PoseLecTrTrainOptions poselectr_options(int epochs, int steps) {
    PoseLecTrTrainOptions o;
    o.data = root_ + "/bop";
    o.model = PoseLecTrConfig::tiny();
    o.model.epochs = epochs;
    o.steps_per_epoch = steps;
    return o;
  }

  static std::string root_;
};
std::string BopPoseTrain::root_;

TEST_F(BopPoseTrain, PoseLecTrTrainsScoresAndPrintsBothBaselines) {
  PoseLecTrTrainOptions o = poselectr_options(2, 2);
  o.out_dir = root_ + "/poselectr";
  const PoseLecTrTrainResult r = train_poselectr(test::device(), o);

  // 6 images x 2 objects per split, less any instance under 10% visible; one training image validates.
  EXPECT_GT(r.train_items, 6u);
  EXPECT_LE(r.train_items, 10u);
  EXPECT_EQ(r.validation.images, 1u);
  EXPECT_TRUE(r.test_split);
  EXPECT_GT(r.test.instances, 6u);
  ASSERT_EQ(r.epochs.size(), 2u);
  EXPECT_EQ(r.losses.size(), 4u);
  ASSERT_GE(r.best_epoch, 1);
  EXPECT_EQ(r.validation.model.add_error_median_d, r.epochs[size_t(r.best_epoch - 1)].add_error_median_d);
  EXPECT_EQ(r.estimates.size(), r.test.instances);
  EXPECT_EQ(bop::read_results_csv(o.out_dir + "/poselectr_results.csv").size(), r.test.instances);
  EXPECT_EQ(bop::read_results_csv(o.out_dir + "/mean_pose_results.csv").size(), r.test.instances);
  expect_box_prior_beats_mean_translation(r.test.box_prior, r.test.mean_pose_report);
}

TEST_F(BopPoseTrain, PoseLecTrTrainsOnJitteredCropsWithAllocentricTargets) {
  PoseLecTrTrainOptions o = poselectr_options(1, 3);
  o.crop_jitter = 0.15;
  o.allocentric = true;
  const PoseLecTrTrainResult r = train_poselectr(test::device(), o);
  ASSERT_EQ(r.losses.size(), 3u);
  for (float loss : r.losses) EXPECT_TRUE(std::isfinite(loss));
  ASSERT_EQ(r.estimates.size(), r.test.instances);
  for (const auto& e : r.estimates) {  // decoded through the crop's ray: still rotations
    EXPECT_LT((e.R * e.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-5);
    EXPECT_TRUE(e.t_m.allFinite());
  }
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

  EXPECT_EQ(r.train_images, 5u);  // one of the 6 validates
  EXPECT_EQ(r.validation.images, 1u);
  EXPECT_EQ(r.test.images, 6u);
  EXPECT_GT(r.test.instances, 6u);
  ASSERT_EQ(r.epochs.size(), 1u);
  EXPECT_EQ(r.losses.size(), 2u);
  EXPECT_EQ(r.best_epoch, 1);
  EXPECT_EQ(r.estimates.size(), r.test.instances);
  expect_box_prior_beats_mean_translation(r.test.box_prior, r.test.mean_pose_report);
}

TEST_F(BopPoseTrain, STPoseTrainsOnJitteredBoxesWithPoETsMetreTranslation) {
  STPoseTrainOptions o;
  o.data = root_ + "/bop";
  o.model = STPoseConfig::tiny();  // the box code, like the demo config: PoET's metres here
  ASSERT_EQ(o.model.translation, STPoseTranslation::BoxCode);
  o.model.image_height = o.model.image_width = 64;
  o.model.translation = STPoseTranslation::Metres;
  o.model.epochs = 1;
  o.steps_per_epoch = 2;
  o.boxes = STPoseBoxSource::Jittered;
  const STPoseTrainResult r = train_stpose(test::device(), o);
  ASSERT_EQ(r.losses.size(), 2u);
  for (float loss : r.losses) EXPECT_TRUE(std::isfinite(loss));
  ASSERT_EQ(r.estimates.size(), r.test.instances);
  for (const auto& e : r.estimates) EXPECT_TRUE(e.t_m.allFinite());
}

// The held-out protocol's images: validation carved out of the training split, disjoint from what trains; the
// test split not even listed (the trainers list and read it only for the final evaluation); without a test split,
// 20% of the training images carved out first, in chunks.
TEST_F(BopPoseTrain, SplitsCarveValidationOutOfTrainingAndLeaveTheTestSplitUnread) {
  const std::string root = root_ + "/bop";
  const std::vector<BopImageKey> all = usable_images(root, "train", 0.1, "test");
  ASSERT_EQ(all.size(), 6u);
  BopSplits s = split_bop_images(root, "train", "test", 0.1, {}, "test");
  EXPECT_TRUE(s.test_split);
  EXPECT_TRUE(s.test.empty());
  EXPECT_EQ(s.val.size(), 1u);
  EXPECT_EQ(s.train.size() + s.val.size(), all.size());
  for (const BopImageKey& v : s.val) EXPECT_EQ(std::count(s.train.begin(), s.train.end(), v), 0);

  s = split_bop_images(root, "train", "no_such_split", 0.1, {.scenes = {}, .carve = {.fraction = 0.2, .chunk = 2}},
                       "test");
  EXPECT_FALSE(s.test_split);
  EXPECT_EQ(s.test.size(), 1u);  // 20% of 6 images, a chunk of round(0.2 x 6) = 1
  EXPECT_EQ(s.val.size(), 1u);
  EXPECT_EQ(s.train.size(), 4u);
  std::set<BopImageKey> seen;
  for (const auto* part : {&s.train, &s.val, &s.test})
    for (const BopImageKey& k : *part) EXPECT_TRUE(seen.insert(k).second) << "image " << k.im_id << " twice";

  test::expect_error([&] { split_bop_images(root, "train", "test", 0.1, {.scenes = {0}, .carve = {}}, "test"); },
                     {"every training image"});
  test::expect_error([&] { split_bop_images(root, "train", "test", 0.1, {.scenes = {5}, .carve = {}}, "test"); },
                     {"validation scene 5"});
}

// Neither trainer reads the test split before its final evaluation: with every file of the test split garbage
// (scene JSON files and images alike), both train every epoch, selecting on validation, and fail only when the
// final evaluation reads the test split. A trainer that listed, loaded or scored the test split earlier would fail
// before its first epoch's report.
TEST_F(BopPoseTrain, NeitherTrainerReadsTheTestSplitBeforeItsFinalEvaluation) {
  namespace fs = std::filesystem;
  const std::string poisoned = root_ + "/poisoned";
  fs::remove_all(poisoned);
  fs::copy(root_ + "/bop", poisoned, fs::copy_options::recursive);
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(poisoned + "/test"))
    if (entry.is_regular_file()) {
      std::ofstream(entry.path()) << "poisoned: the test split is read only by the final evaluation\n";
      ++files;
    }
  ASSERT_GT(files, 6u);

  std::vector<int> epochs;
  BopPoseCallbacks cb;
  cb.epoch = [&](const BopPoseEpochReport& r) { epochs.push_back(r.epoch); };
  PoseLecTrTrainOptions p = poselectr_options(2, 1);
  p.data = poisoned;
  p.model.early_stopping_patience = 5;
  test::expect_error([&] { train_poselectr(test::device(), p, cb); }, {"poisoned/test/"});
  EXPECT_EQ(epochs, (std::vector<int>{1, 2}));

  epochs.clear();
  STPoseTrainOptions o;
  o.data = poisoned;
  o.model = STPoseConfig::tiny();
  o.model.image_height = o.model.image_width = 64;
  o.model.epochs = 2;
  o.steps_per_epoch = 1;
  test::expect_error([&] { train_stpose(test::device(), o, cb); }, {"poisoned/test/"});
  EXPECT_EQ(epochs, (std::vector<int>{1, 2}));
}

// A set the tiny models learn something from in a test's time: one asymmetric object (the drill), one instance per
// image, near (300-450 mm) and turned by up to 90 deg, 350 images per split (52 of the training split validate).
class BopPoseLearning : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (std::filesystem::temp_directory_path() / fmt::format("vkpose_bop_pose_learning_{}", ::getpid())).string();
    std::filesystem::remove_all(root_);
    synth::BopSynthConfig data;
    data.seed = 3;
    data.width = 160, data.height = 120;
    data.obj_ids = {6};
    data.images_per_scene = 350;
    data.objects_per_image = 1;
    data.occlusion_probability = 0.0;
    data.max_rotation_deg = 90;
    data.z_min_mm = 300, data.z_max_mm = 450;
    synth::generate_bop(root_, data, test::device());  // both splits in one call: one set of objects, i.i.d. images
  }
  static void TearDownTestSuite() { std::filesystem::remove_all(root_); }

  // Per test instance: the rotation error (deg) of `estimates_csv`'s estimate, against the test split's ground truth.
  static std::map<int, double> rotation_errors(const std::string& estimates_csv) {
    const bop::Scene scene = bop::read_scene(bop::scene_dir(root_, "test", 0));
    std::map<int, double> out;
    for (const bop::PoseEstimate& e : bop::read_results_csv(estimates_csv))
      out[e.im_id] = metrics::rotation_error_deg(e.R, scene.gt.at(e.im_id).at(0).R_m2c);
    return out;
  }

  static std::string root_;
};
std::string BopPoseLearning::root_;

// PoseLecTr learns from the pixels: on the test split, scored once with the epoch selected on validation, it beats
// the box prior (what it outputs if it ignores the pixels: the constant its standardized targets start from).
// Margins: its median ADD(-S) error below 0.95 of the box prior's (measured: 0.90, 0.211 against 0.234 d; the
// mean pose's is 0.556), and its rotation error below the box prior's (the object's mean rotation) by more than
// three standard errors of the per-instance paired difference (measured: 4.0 deg lower, 5.7 standard errors).
TEST_F(BopPoseLearning, PoseLecTrBeatsTheBoxPriorOnTheTestSplit) {
  PoseLecTrTrainOptions o;
  o.data = root_;
  o.model = PoseLecTrConfig::tiny();
  o.model.batch = 16;
  o.model.epochs = 4;
  o.model.lr_decay_per_epoch = 1.0;
  o.model.early_stopping_patience = 4;
  o.steps_per_epoch = 60;
  o.max_test_items = 200;
  o.out_dir = root_ + "/poselectr";
  const PoseLecTrTrainResult r = train_poselectr(test::device(), o);
  ASSERT_EQ(r.test.instances, 200u);
  const double model = r.test.model.add_error_median_d, prior = r.test.box_prior.add_error_median_d;
  EXPECT_LT(model, 0.95 * prior) << "median ADD(-S) error: PoseLecTr " << model << " d, box prior " << prior << " d";
  EXPECT_LT(r.test.model.add_error_median_d, 0.5 * r.test.mean_pose.add_error_median_d);

  const std::map<int, double> learned = rotation_errors(o.out_dir + "/poselectr_results.csv");
  const std::map<int, double> mean = rotation_errors(o.out_dir + "/mean_pose_results.csv");  // the prior's rotation
  ASSERT_EQ(learned.size(), 200u);
  ASSERT_EQ(mean.size(), 200u);
  double sum = 0, sq = 0;
  for (const auto& [im, e] : learned) {
    const double d = mean.at(im) - e;
    sum += d, sq += d * d;
  }
  const double gain = sum / 200, se = std::sqrt((sq / 200 - gain * gain) / 199);
  EXPECT_GT(gain, 3 * se) << "rotation error: PoseLecTr lower by " << gain << " deg on average, standard error " << se;
}

// STPose at this size (an eighth-width ResNet50, one encoder layer, 64 px) learns the box geometry and the mean
// rotation within a test's time: on the test split it beats the mean-pose baseline (the mean training pose of the
// object, which ignores the image and the box; an untrained STPose is far worse, its rotations random) with its
// median ADD(-S) error below 0.6 of the baseline's (measured: 0.46, 0.252 against 0.545 d). It does not beat the
// box prior here (0.252 against 0.254 d; at 300 steps 0.215 against 0.225, within the noise), so that is not
// asserted: README's STPose runs need about 1400 steps of a larger model for it.
TEST_F(BopPoseLearning, STPoseBeatsTheMeanPoseOnTheTestSplit) {
  STPoseTrainOptions o;
  o.data = root_;
  o.model = STPoseConfig::tiny();
  o.model.image_height = o.model.image_width = 64;
  o.model.backbone_width_divisor = 8;
  o.model.encoder_layers = 1;
  o.model.batch = 4;
  o.model.lr = 5e-4;
  o.model.epochs = 2;
  o.steps_per_epoch = 40;
  const STPoseTrainResult r = train_stpose(test::device(), o);
  ASSERT_EQ(r.test.instances, 100u);
  const double model = r.test.model.add_error_median_d, mean = r.test.mean_pose.add_error_median_d;
  EXPECT_LT(model, 0.6 * mean) << "median ADD(-S) error: STPose " << model << " d, mean pose " << mean << " d";
  EXPECT_LT(r.test.model.rotation_error_deg_median, 1.1 * r.test.box_prior.rotation_error_deg_median)
      << "it has learned the mean rotation (a random one is off by about 120 deg)";
}

}  // namespace
}  // namespace vkp
