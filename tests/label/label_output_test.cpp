// The labeler's BOP output (label_output.h): scene_gt_info.json as the BOP toolkit's calc_gt_info.py computes it,
// from each object's full silhouette on the enlarged canvas, checked by hand on boxes facing the camera.
#include "label/label_output.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "data/bop.h"
#include "render/mesh.h"
#include "test_support.h"

namespace vkp::label {
namespace {

namespace fs = std::filesystem;

class LabelOutput : public test::TempDirTest {};

// A 64x48 image, fx = fy = 100, principal point (32, 24); two 210 x 210 x 2 mm boxes 1 m away, facing the camera.
// Their faces at z 999 and 1001 mm project to 21.02 .. 21.04 pixel-wide squares, whose edges lie within 0.05 px
// of the half-pixel lines, so each covers 21 x 21 pixel centres: 441 pixels, rows 14..34.
// - obj 1, centred on the left border (x = -320 mm, u = 0): columns -10..10, of which 0..10 are in the image:
//   px_count_visib 11 * 21 = 231, visib_fract 231 / 441, bbox_obj [-10, 14, 20, 20], bbox_visib [0, 14, 10, 20].
// - obj 2, inside (x = 130 mm, u = 45): columns 35..55, visib_fract 1, both boxes [35, 14, 20, 20].
// The sequence's depth image has no measurement left of column 5: obj 1 has 6 * 21 = 126 valid pixels.
TEST_F(LabelOutput, ObjectCutByTheBorderHasItsFullSilhouetteInGtInfo) {
  const std::string models = path("models"), scene_dir = path("scene");
  fs::create_directories(models);
  save_ply(make_box(210, 210, 2), models + "/obj_000001.ply");
  save_ply(make_box(210, 210, 2), models + "/obj_000002.ply");
  bop::SceneGt labels;
  labels[0] = {{1, Eigen::Matrix3d::Identity(), {-0.32, 0, 1.0}}, {2, Eigen::Matrix3d::Identity(), {0.13, 0, 1.0}}};
  bop::CameraInfo camera;
  camera.K << 100, 0, 32, 0, 100, 24, 0, 0, 1;
  camera.depth_scale = 0.1;
  const bop::SceneCamera cameras = {{0, camera}};
  data::ImageF32 depth_m(64, 48, 1, 1.0f);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 5; ++x) depth_m.at(x, y) = 0;
  fs::create_directories(fs::path(bop::depth_path(scene_dir, 0)).parent_path());
  bop::write_depth(bop::depth_path(scene_dir, 0), depth_m, camera.depth_scale);

  const std::string out = path("labels");
  write_labels(out, labels, cameras, {64, 48}, models, true, test::device(), nullptr, scene_dir);
  const bop::Scene written = bop::read_scene(out);
  ASSERT_EQ(written.gt_info.at(0).size(), 2u);
  const bop::GtInfo& cut = written.gt_info.at(0)[0];
  EXPECT_EQ(cut.px_count_all, 441);
  EXPECT_EQ(cut.px_count_visib, 231);
  EXPECT_EQ(cut.px_count_valid, 126);
  EXPECT_NEAR(cut.visib_fract, 231.0 / 441.0, 1e-4);
  EXPECT_LT(cut.visib_fract, 1.0);
  EXPECT_EQ(cut.bbox_obj, (std::array<int, 4>{-10, 14, 20, 20}));
  EXPECT_LT(cut.bbox_obj[0], 0);
  EXPECT_EQ(cut.bbox_visib, (std::array<int, 4>{0, 14, 10, 20}));
  const bop::GtInfo& inside = written.gt_info.at(0)[1];
  EXPECT_EQ(inside.px_count_all, 441);
  EXPECT_EQ(inside.px_count_visib, 441);
  EXPECT_EQ(inside.px_count_valid, 441);
  EXPECT_EQ(inside.visib_fract, 1.0);
  EXPECT_EQ(inside.bbox_obj, (std::array<int, 4>{35, 14, 20, 20}));
  EXPECT_EQ(inside.bbox_visib, (std::array<int, 4>{35, 14, 20, 20}));
  // mask/ holds the silhouette's image part: the cut box's 231 pixels.
  const data::ImageU8 mask = bop::read_mask(bop::mask_path(out, 0, 0));
  int on = 0;
  for (uint8_t p : mask.pixels) on += p != 0;
  EXPECT_EQ(on, 231);

  // Without the sequence's depth, px_count_valid counts where the labelled objects' render has depth.
  const std::string out_no_depth = path("labels_no_depth");
  write_labels(out_no_depth, labels, cameras, {64, 48}, models, true, test::device(), nullptr);
  const bop::GtInfo cut_no_depth = bop::read_scene(out_no_depth).gt_info.at(0)[0];
  EXPECT_EQ(cut_no_depth.px_count_valid, 231);
  EXPECT_EQ(cut_no_depth.px_count_all, 441);

  // A depth image of another size is an error naming it.
  bop::write_depth(bop::depth_path(scene_dir, 0), data::ImageF32(32, 24, 1, 1.0f), camera.depth_scale);
  test::expect_error(
      [&] {
        write_labels(path("labels_bad"), labels, cameras, {64, 48}, models, true, test::device(), nullptr, scene_dir);
      },
      {bop::depth_path(scene_dir, 0), "32x24 pixels", "64x48"});
}

}  // namespace
}  // namespace vkp::label
