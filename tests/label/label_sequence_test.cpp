// `vkpose label` end to end on a small synthetic RGB-D sequence: label error thresholds, stages no worse than the
// one before, a chain break that names its frame and keeps the labels before it, atomic output files.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "data/bop.h"
#include "data/text_io.h"
#include "label/labeler.h"
#include "label/synth_rgbd_sequence.h"
#include "test_support.h"

namespace vkp::label {
namespace {

namespace fs = std::filesystem;

// One small sequence for the whole suite: 36 frames at 320x240 (rendering it is most of the cost).
class LabelSequence : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (fs::temp_directory_path() / fmt::format("vkpose_label_sequence_{}", ::getpid())).string();
    fs::remove_all(root_);
    RgbdSequenceConfig c;
    c.width = 320, c.height = 240, c.frames = 36, c.seed = 11;
    c.arc_deg = 12;  // the camera speed of the 300-frame default, about: 36 frames swing less far
    generate_rgbd_sequence(root_, c, test::device());
    scene_ = rgbd_sequence_scene_dir(root_, c);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  LabelOptions options(const std::string& scene, const std::string& out) const {
    LabelOptions o;
    o.scene_dir = scene;
    o.first_frame_path = scene_ + "/scene_gt_0.json";
    o.out_dir = out;
    o.models_dir = root_ + "/models";
    o.gt_path = scene_ + "/scene_gt.json";
    o.loop_min_gap = 15;  // the short sequence's swing still comes back to its start
    return o;
  }
  static std::string root_, scene_;
};
std::string LabelSequence::root_, LabelSequence::scene_;

TEST_F(LabelSequence, LabelsEveryFrameWithinThresholdsAndEachStageNoWorse) {
  const std::string out = root_ + "/labels";
  const LabelReport r = label_sequence(options(scene_, out), test::device());
  ASSERT_EQ(r.im_ids.size(), 36u);
  ASSERT_EQ(r.errors.size(), 3u);
  std::string table = format_stage_table(r.errors);
  const StageErrors& last = r.errors.back();
  EXPECT_LT(last.label_add_mean_mm, 2.0) << table;
  EXPECT_LT(last.label_rotation_mean_deg, 0.5) << table;
  for (size_t s = 1; s < r.errors.size(); ++s) {
    // "No worse" up to 1 micrometre / 1e-4 degree of solver noise.
    EXPECT_LE(r.errors[s].label_add_mean_mm, r.errors[s - 1].label_add_mean_mm + 1e-3) << table;
    EXPECT_LE(r.errors[s].trajectory_mean_deg, r.errors[s - 1].trajectory_mean_deg + 1e-4) << table;
  }
  EXPECT_GT(r.loop_closures, 0);

  // The BOP output reads back: every frame, the recovered camera, masks where the objects are.
  const bop::Scene written = bop::read_scene(out);
  EXPECT_EQ(written.gt.size(), 36u);
  EXPECT_EQ(written.gt_info.size(), 36u);
  ASSERT_TRUE(written.camera.at(35).R_w2c.has_value());
  EXPECT_GT(written.gt_info.at(20).at(0).px_count_visib, 100);
  EXPECT_TRUE(fs::exists(bop::mask_visib_path(out, 35, 0)));
  for (const auto& entry : fs::recursive_directory_iterator(out))
    EXPECT_EQ(entry.path().filename().string().rfind(".tmp", 0), std::string::npos) << entry.path();
}

TEST_F(LabelSequence, ChainBreakNamesTheFrameAndKeepsTheLabelsBefore) {
  const std::string broken = root_ + "/broken";
  fs::remove_all(broken);
  fs::copy(scene_, broken, fs::copy_options::recursive);
  // Frame 20 is lost: a blank image without depth.
  bop::write_rgb(bop::rgb_path(broken, 20), data::ImageU8(320, 240, 3, 0));
  bop::write_depth(bop::depth_path(broken, 20), data::ImageF32(320, 240, 1, 0.0f), 0.1);
  const std::string out = root_ + "/broken_labels";
  LabelOptions o = options(broken, out);
  o.masks = false;
  test::expect_error([&] { label_sequence(o, test::device()); },
                     {broken, "chain breaks at frame 20", "after frame 19", "frames 0..19"});
  const bop::SceneGt labels = bop::read_scene_gt(out + "/scene_gt.json");
  EXPECT_EQ(labels.size(), 20u);
  EXPECT_EQ(labels.rbegin()->first, 19);
}

TEST_F(LabelSequence, FrameWithoutFeaturesFallsBackToIcp) {
  const std::string blank = root_ + "/blank";
  fs::remove_all(blank);
  fs::copy(scene_, blank, fs::copy_options::recursive);
  // Frame 10 keeps its depth but its image is blank: no marker, no SIFT keypoint.
  bop::write_rgb(bop::rgb_path(blank, 10), data::ImageU8(320, 240, 3, 128));
  LabelOptions o = options(blank, root_ + "/blank_labels");
  o.masks = false;
  const LabelReport r = label_sequence(o, test::device());
  EXPECT_NE(std::find(r.icp_only_frames.begin(), r.icp_only_frames.end(), 10), r.icp_only_frames.end());
  EXPECT_NE(std::find(r.few_marker_frames.begin(), r.few_marker_frames.end(), 10), r.few_marker_frames.end());
  EXPECT_LT(r.errors.back().label_add_mean_mm, 3.0) << format_stage_table(r.errors);
}

}  // namespace
}  // namespace vkp::label
