// BOP readers on fixture files in the real layout, their errors on malformed files (file, line and key named),
// writer -> reader round trips (JSON, images, results CSV) and the mm <-> metre conversion at the boundary.
#include "data/bop.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>

#include "test_support.h"

namespace vkp {
namespace {

using test::write_text;

namespace fs = std::filesystem;

// As the BOP toolkit writes them: one top-level key per line.
const char* kSceneGt =
    "{\n"
    "  \"0\": [{\"cam_R_m2c\": [1, 0, 0, 0, 1, 0, 0, 0, 1], \"cam_t_m2c\": [10.5, -20.0, 800.0], \"obj_id\": 1}, "
    "{\"cam_R_m2c\": [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], \"cam_t_m2c\": [0, 0, 1000], \"obj_id\": 5}],\n"
    "  \"3\": [{\"cam_R_m2c\": [1, 0, 0, 0, 1, 0, 0, 0, 1], \"cam_t_m2c\": [-1.25, 2.5, 650.75], \"obj_id\": 1}]\n"
    "}\n";
const char* kSceneCamera =
    "{\n"
    "  \"0\": {\"cam_K\": [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0], \"depth_scale\": 1.0},\n"
    "  \"3\": {\"cam_K\": [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0], \"cam_R_w2c\": [1, 0, "
    "0, "
    "0, 1, 0, 0, 0, 1], \"cam_t_w2c\": [100, 200, 300], \"depth_scale\": 0.1, \"elev\": 45, \"mode\": 0}\n"
    "}\n";
const char* kSceneGtInfo =
    "{\n"
    "  \"0\": [{\"bbox_obj\": [244, 150, 44, 58], \"bbox_visib\": [244, 150, 44, 58], \"px_count_all\": 1826, "
    "\"px_count_valid\": 1826, \"px_count_visib\": 1826, \"visib_fract\": 1.0}, {\"bbox_obj\": [-1, -1, -1, -1], "
    "\"bbox_visib\": [-1, -1, -1, -1], \"px_count_visib\": 0, \"visib_fract\": 0.0}],\n"
    "  \"3\": [{\"bbox_obj\": [1, 2, 3, 4], \"bbox_visib\": [1, 2, 3, 3], \"px_count_visib\": 9, \"visib_fract\": "
    "0.75}]\n"
    "}\n";
// Pretty-printed (indent 2), as some tools write it, so line numbers inside an entry are checked too.
const char* kModelsInfo = R"({
  "1": {
    "diameter": 102.099,
    "min_x": -37.9343, "min_y": -38.7996, "min_z": -45.8845,
    "size_x": 75.8686, "size_y": 77.5992, "size_z": 91.769
  },
  "10": {
    "diameter": 164.628, "min_x": -50, "min_y": -54, "min_z": -30, "size_x": 100, "size_y": 108, "size_z": 60,
    "symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]
  },
  "13": {
    "diameter": 172.06, "min_x": -80, "min_y": -80, "min_z": -27, "size_x": 160, "size_y": 160, "size_z": 54,
    "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 5]}]
  }
}
)";

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

class BopTest : public test::TempDirTest {};

TEST_F(BopTest, ReadsSceneGtInMetres) {
  write_text(path("scene_gt.json"), kSceneGt);
  const bop::SceneGt gt = bop::read_scene_gt(path("scene_gt.json"));
  ASSERT_EQ(gt.size(), 2u);
  ASSERT_EQ(gt.at(0).size(), 2u);
  EXPECT_EQ(gt.at(0)[0].obj_id, 1);
  EXPECT_EQ(gt.at(0)[1].obj_id, 5);
  EXPECT_DOUBLE_EQ(gt.at(0)[0].t_m2c_m.x(), 0.0105);
  EXPECT_DOUBLE_EQ(gt.at(0)[0].t_m2c_m.z(), 0.8);
  EXPECT_DOUBLE_EQ(gt.at(0)[1].R_m2c(0, 1), -1.0);  // row-major: second number is row 0, column 1
  EXPECT_DOUBLE_EQ(gt.at(0)[1].R_m2c(1, 0), 1.0);
  EXPECT_DOUBLE_EQ(gt.at(3)[0].t_m2c_m.y(), 0.0025);
}

TEST_F(BopTest, ReadsCameraGtInfoAndModelsInfo) {
  write_text(path("scene_camera.json"), kSceneCamera);
  write_text(path("scene_gt_info.json"), kSceneGtInfo);
  write_text(path("models_info.json"), kModelsInfo);
  const bop::SceneCamera cam = bop::read_scene_camera(path("scene_camera.json"));
  EXPECT_DOUBLE_EQ(cam.at(0).K(0, 0), 572.4114);
  EXPECT_DOUBLE_EQ(cam.at(0).K(1, 2), 242.04899);
  EXPECT_DOUBLE_EQ(cam.at(0).K(2, 2), 1.0);
  EXPECT_FALSE(cam.at(0).R_w2c.has_value());
  EXPECT_DOUBLE_EQ(cam.at(3).depth_scale, 0.1);
  ASSERT_TRUE(cam.at(3).t_w2c_m.has_value());
  EXPECT_DOUBLE_EQ(cam.at(3).t_w2c_m->z(), 0.3);

  const bop::SceneGtInfo info = bop::read_scene_gt_info(path("scene_gt_info.json"));
  EXPECT_EQ(info.at(0)[0].bbox_obj, (std::array<int, 4>{244, 150, 44, 58}));
  EXPECT_EQ(info.at(0)[0].px_count_all, 1826);
  EXPECT_EQ(info.at(0)[1].px_count_all, -1);  // absent
  EXPECT_DOUBLE_EQ(info.at(3)[0].visib_fract, 0.75);

  const bop::ModelsInfo models = bop::read_models_info(path("models_info.json"));
  ASSERT_EQ(models.size(), 3u);
  EXPECT_DOUBLE_EQ(models.at(1).diameter_m, 0.102099);
  EXPECT_DOUBLE_EQ(models.at(1).min_m.z(), -0.0458845);
  EXPECT_DOUBLE_EQ(models.at(1).size_m.y(), 0.0775992);
  EXPECT_FALSE(models.at(1).symmetric());
  ASSERT_EQ(models.at(10).symmetries_discrete.size(), 1u);
  EXPECT_DOUBLE_EQ(models.at(10).symmetries_discrete[0](0, 0), -1.0);
  ASSERT_EQ(models.at(13).symmetries_continuous.size(), 1u);
  EXPECT_DOUBLE_EQ(models.at(13).symmetries_continuous[0].offset_m.z(), 0.005);
  EXPECT_TRUE(models.at(13).symmetric());
}

TEST_F(BopTest, ReadSceneChecksTheFilesAgainstEachOther) {
  const std::string dir = path("test/000002");
  write_text(dir + "/scene_gt.json", kSceneGt);
  write_text(dir + "/scene_camera.json", kSceneCamera);
  write_text(dir + "/scene_gt_info.json", kSceneGtInfo);
  const bop::Scene scene = bop::read_scene(bop::scene_dir(path(""), "test", 2));
  EXPECT_EQ(scene.gt.size(), 2u);
  EXPECT_EQ(scene.gt_info.at(0).size(), 2u);

  // Wrong count: image 3 has one instance in scene_gt.json but two in scene_gt_info.json.
  write_text(dir + "/scene_gt_info.json", replace(kSceneGtInfo, "\"visib_fract\": 0.75}]",
                                                  "\"visib_fract\": 0.75}, {\"bbox_obj\": [1, 2, 3, 4], "
                                                  "\"bbox_visib\": [1, 2, 3, 3], \"px_count_visib\": 9, "
                                                  "\"visib_fract\": 0.75}]"));
  test::expect_error([&] { bop::read_scene(dir); },
                     {"scene_gt_info.json:3:", "image 3 has 2 instances", "scene_gt.json has 1"});
  // An annotated image without a camera.
  write_text(dir + "/scene_gt_info.json", kSceneGtInfo);
  write_text(dir + "/scene_camera.json", replace(kSceneCamera, "\"3\": {", "\"4\": {"));
  test::expect_error([&] { bop::read_scene(dir); },
                     {"scene_gt.json:3:", "image 3 has no entry in", "scene_camera.json"});
}

TEST_F(BopTest, MalformedJsonNamesFileLineAndKey) {
  const std::string p = path("scene_gt.json");
  write_text(p, replace(kSceneGt, "\"cam_t_m2c\": [-1.25, 2.5, 650.75], ", ""));
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:3:", "/3/0", "missing key \"cam_t_m2c\""});
  write_text(p, replace(kSceneGt, "[0, 0, 1000]", "[0, 1000]"));
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:2:", "/0/1/cam_t_m2c", "2 numbers, expected 3"});
  write_text(p, replace(kSceneGt, "[-1.25, 2.5, 650.75]", "[-1.25, NaN, 650.75]"));
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:3:", "JSON syntax error"});
  write_text(p, replace(kSceneGt, "[-1.25, 2.5, 650.75]", "[-1.25, null, 650.75]"));  // how NaN gets written
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:3:", "/3/0/cam_t_m2c", "element 1 is null"});
  write_text(p, std::string(kSceneGt).substr(0, 120));  // truncated file
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:2:", "JSON syntax error"});
  write_text(p, replace(kSceneGt, "\"3\":", "\"three\":"));
  test::expect_error([&] { bop::read_scene_gt(p); }, {"scene_gt.json:3:", "\"three\" is not an image id"});
  test::expect_error([&] { bop::read_scene_gt(path("absent.json")); }, {"absent.json", "cannot open"});

  const std::string m = path("models_info.json");
  write_text(m, replace(kModelsInfo, "\"size_x\": 160, ", ""));
  test::expect_error([&] { bop::read_models_info(m); }, {"models_info.json:11:", "/13", "missing key \"size_x\""});
  write_text(m, replace(kModelsInfo, "\"diameter\": 164.628", "\"diameter\": \"big\""));
  test::expect_error([&] { bop::read_models_info(m); }, {"models_info.json:8:", "/10/diameter", "expected a number"});
  write_text(m, replace(kModelsInfo, "0, 0, 0, 1]]", "0, 0, 1]]"));
  test::expect_error([&] { bop::read_models_info(m); },
                     {"models_info.json:9:", "/10/symmetries_discrete", "15 numbers, expected 16"});

  const std::string c = path("scene_camera.json");
  write_text(c, replace(kSceneCamera, "\"cam_t_w2c\": [100, 200, 300], ", ""));
  test::expect_error([&] { bop::read_scene_camera(c); }, {"scene_camera.json:3:", "/3", "missing key \"cam_t_w2c\""});
  const std::string i = path("scene_gt_info.json");
  write_text(i, replace(kSceneGtInfo, "\"px_count_visib\": 9, ", ""));
  test::expect_error([&] { bop::read_scene_gt_info(i); },
                     {"scene_gt_info.json:3:", "/3/0", "missing key \"px_count_visib\""});
}

TEST_F(BopTest, JsonWritersRoundTrip) {
  bop::Scene scene;
  scene.gt[0] = {{7, Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix(),
                  Eigen::Vector3d(0.0123, -0.0456, 0.789)}};
  scene.gt[12] = {{1, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1)},
                  {2, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1, 0, 1)}};
  bop::CameraInfo cam;
  cam.K << 500, 0, 320.5, 0, 501, 240.25, 0, 0, 1;
  cam.depth_scale = 0.1;
  scene.camera[0] = cam;
  cam.R_w2c = Eigen::Matrix3d::Identity();
  cam.t_w2c_m = Eigen::Vector3d(0.5, 0.25, 0.125);
  scene.camera[12] = cam;
  bop::GtInfo info;
  info.bbox_obj = {1, 2, 30, 40};
  info.bbox_visib = {1, 2, 30, 20};
  info.px_count_all = 1200;
  info.px_count_valid = 1100;
  info.px_count_visib = 600;
  info.visib_fract = 0.5;
  scene.gt_info[0] = {info};
  scene.gt_info[12] = {info, info};
  bop::write_scene(path("scene"), scene);
  const bop::Scene back = bop::read_scene(path("scene"));
  ASSERT_EQ(back.gt.size(), 2u);
  EXPECT_EQ(back.gt.at(0)[0].obj_id, 7);
  EXPECT_TRUE(back.gt.at(0)[0].R_m2c.isApprox(scene.gt[0][0].R_m2c, 1e-15));
  EXPECT_NEAR((back.gt.at(0)[0].t_m2c_m - scene.gt[0][0].t_m2c_m).norm(), 0, 1e-15);
  EXPECT_EQ(back.gt.at(12).size(), 2u);
  EXPECT_TRUE(back.camera.at(12).K.isApprox(cam.K));
  EXPECT_DOUBLE_EQ(back.camera.at(12).depth_scale, 0.1);
  EXPECT_NEAR((*back.camera.at(12).t_w2c_m - *cam.t_w2c_m).norm(), 0, 1e-15);
  EXPECT_FALSE(back.camera.at(0).R_w2c.has_value());
  EXPECT_EQ(back.gt_info.at(12)[1].bbox_visib, info.bbox_visib);
  EXPECT_EQ(back.gt_info.at(12)[1].px_count_valid, 1100);
  // One image per line, as the BOP toolkit writes, in numeric (not string) order of the ids.
  std::ifstream in(path("scene/scene_gt.json"));
  std::string line1, line2, line3;
  std::getline(in, line1), std::getline(in, line2), std::getline(in, line3);
  EXPECT_EQ(line1, "{");
  EXPECT_EQ(line2.rfind("  \"0\": [", 0), 0u) << line2;
  EXPECT_EQ(line3.rfind("  \"12\": [", 0), 0u) << line3;

  bop::ModelsInfo models;
  models[3].diameter_m = 0.15;
  models[3].min_m = {-0.05, -0.06, -0.07};
  models[3].size_m = {0.1, 0.12, 0.14};
  Eigen::Matrix4d flip = Eigen::Matrix4d::Identity();
  flip(0, 0) = flip(1, 1) = -1;
  flip(2, 3) = 0.002;
  models[3].symmetries_discrete = {flip};
  models[4].diameter_m = 0.2;
  models[4].symmetries_continuous = {{Eigen::Vector3d::UnitY(), Eigen::Vector3d(0, 0.001, 0)}};
  bop::write_models_info(path("models_info.json"), models);
  const bop::ModelsInfo mb = bop::read_models_info(path("models_info.json"));
  EXPECT_DOUBLE_EQ(mb.at(3).diameter_m, 0.15);
  EXPECT_NEAR((mb.at(3).size_m - models[3].size_m).norm(), 0, 1e-15);
  EXPECT_NEAR((mb.at(3).symmetries_discrete[0] - flip).norm(), 0, 1e-15);
  EXPECT_NEAR(mb.at(4).symmetries_continuous[0].offset_m.y(), 0.001, 1e-15);

  scene.gt[0][0].t_m2c_m.x() = std::nan("");
  test::expect_error([&] { bop::write_scene_gt(path("bad.json"), scene.gt); }, {"bad.json", "image 0", "non-finite"});
}

TEST_F(BopTest, ImagesRoundTripWithDepthInMetres) {
  const std::string scene = path("train_pbr/000000");
  data::ImageU8 rgb(5, 3, 3);
  for (size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = uint8_t(i * 7 % 251);
  bop::write_rgb(bop::rgb_path(scene, 4), rgb);
  EXPECT_EQ(bop::rgb_path(scene, 4), scene + "/rgb/000004.png");
  const data::ImageU8 rgb_back = bop::read_rgb(bop::rgb_path(scene, 4));
  EXPECT_EQ(rgb_back.width, 5);
  EXPECT_EQ(rgb_back.channels, 3);
  EXPECT_EQ(rgb_back.pixels, rgb.pixels);  // PNG is lossless and the channel order survives

  data::ImageF32 depth(4, 2, 1, 0.0f);
  depth.at(1, 0) = 0.8123f;
  depth.at(3, 1) = 6.5f;
  bop::write_depth(bop::depth_path(scene, 4), depth, 0.1);  // units of 0.1 mm
  const data::ImageF32 depth_back = bop::read_depth(bop::depth_path(scene, 4), 0.1);
  EXPECT_NEAR(depth_back.at(1, 0), 0.8123f, 1e-6);
  EXPECT_NEAR(depth_back.at(3, 1), 6.5f, 1e-6);
  EXPECT_EQ(depth_back.at(0, 0), 0.0f);
  // The stored integers: 8123 and 65000 units (read with depth_scale 1, each unit is 1 mm).
  const data::ImageF32 raw = bop::read_depth(bop::depth_path(scene, 4), 1.0);
  EXPECT_NEAR(raw.at(1, 0), 8.123f, 1e-6);
  EXPECT_NEAR(raw.at(3, 1), 65.0f, 1e-5);
  depth.at(0, 0) = 7.0f;  // 70000 units
  test::expect_error([&] { bop::write_depth(path("d.png"), depth, 0.1); }, {"d.png", "pixel (0, 0)", "uint16"});

  data::ImageU8 mask(3, 2, 1, 0);
  mask.at(2, 1) = 255;
  bop::write_mask(bop::mask_visib_path(scene, 4, 2), mask);
  EXPECT_EQ(bop::mask_visib_path(scene, 4, 2), scene + "/mask_visib/000004_000002.png");
  EXPECT_EQ(bop::read_mask(bop::mask_visib_path(scene, 4, 2)).pixels, mask.pixels);
  EXPECT_EQ(bop::mask_path(scene, 0, 1), scene + "/mask/000000_000001.png");
  test::expect_error([&] { bop::read_rgb(bop::rgb_path(scene, 9)); }, {"000009.png", "no such image"});
  write_text(scene + "/rgb/000010.png", "not a png");
  test::expect_error([&] { bop::read_rgb(bop::rgb_path(scene, 10)); }, {"000010.png", "cannot decode"});
  EXPECT_EQ(bop::model_path("/d", 3), "/d/models/obj_000003.ply");
}

const char* kResults =
    "scene_id,im_id,obj_id,score,R,t,time\n"
    "48,1,1,0.92,0.0964 -0.9948 0.0338 -0.6121 -0.0325 0.7902 -0.7850 -0.0967 -0.6120,-2.8 35.1 990.6,0.21\n"
    "48,2,5,1.0,1 0 0 0 1 0 0 0 1,0 0 1000,-1\n";

TEST_F(BopTest, ResultsCsvReadsWritesAndRejectsMalformedRows) {
  write_text(path("r.csv"), kResults);
  const auto rows = bop::read_results_csv(path("r.csv"));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].scene_id, 48);
  EXPECT_EQ(rows[0].im_id, 1);
  EXPECT_DOUBLE_EQ(rows[0].score, 0.92);
  EXPECT_DOUBLE_EQ(rows[0].R(0, 1), -0.9948);
  EXPECT_DOUBLE_EQ(rows[0].R(2, 0), -0.7850);
  EXPECT_DOUBLE_EQ(rows[0].t_m.z(), 0.9906);
  EXPECT_DOUBLE_EQ(rows[0].time_s, 0.21);
  EXPECT_DOUBLE_EQ(rows[1].time_s, -1);

  bop::write_results_csv(path("w.csv"), rows);
  const auto back = bop::read_results_csv(path("w.csv"));
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].obj_id, 5);
  EXPECT_TRUE(back[0].R == rows[0].R);
  EXPECT_NEAR((back[0].t_m - rows[0].t_m).norm(), 0, 1e-15);

  write_text(path("r.csv"), replace(kResults, ",-2.8 35.1 990.6,0.21", ""));
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); },
                     {"r.csv:2:", "5 fields, expected 7", "truncated line"});
  write_text(path("r.csv"), replace(kResults, "0.92", "nan"));
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:2:", "score \"nan\"", "NaN"});
  write_text(path("r.csv"), replace(kResults, "0 0 1,0 0 1000", "0 0,0 0 1000"));
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:3:", "R ", "8 numbers, expected 9"});
  write_text(path("r.csv"), replace(kResults, "0 0 1000", "0 0 1e999"));
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:3:", "t ", "not a number"});
  // Without the header line (the toolkit reads line 1 as data unless it holds the header): the same estimates, and
  // a malformed first line is an error at line 1.
  const std::string headerless = std::string(kResults).substr(std::string(kResults).find('\n') + 1);
  ASSERT_EQ(headerless.substr(0, 3), "48,");
  write_text(path("r.csv"), headerless);
  const auto without = bop::read_results_csv(path("r.csv"));
  ASSERT_EQ(without.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(without[i].obj_id, rows[i].obj_id);
    EXPECT_TRUE(without[i].R == rows[i].R);
    EXPECT_TRUE(without[i].t_m == rows[i].t_m);
    EXPECT_EQ(without[i].score, rows[i].score);
  }
  write_text(path("r.csv"), replace(headerless, "48,1,1,", "48,1,"));
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:1:", "fields, expected 7"});
  write_text(path("r.csv"), "scene_id,im_id,obj_id,score,R,t,time\n");
  EXPECT_TRUE(bop::read_results_csv(path("r.csv")).empty());
}

}  // namespace
}  // namespace vkp
