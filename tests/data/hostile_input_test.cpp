// Values that used to be read silently wrong: ids past an int wrap no more, rotations and camera matrices are
// checked where they enter (a small deviation repaired, said on stderr; anything else an error naming the file
// and where), absurd diameters and empty event files are refused, and an output written through TextWriter
// leaves the old file whole when it is abandoned.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>

#include "data/bop.h"
#include "data/event_camera.h"
#include "data/event_image.h"
#include "data/text_io.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp {
namespace {

using test::read_text;
using test::write_text;

namespace fs = std::filesystem;

std::string gt_with(const std::string& R, const std::string& obj_id) {
  return "{\n  \"0\": [{\"cam_R_m2c\": [" + R + "], \"cam_t_m2c\": [0, 0, 500], \"obj_id\": " + obj_id + "}]\n}\n";
}

const std::string kIdentity = "1, 0, 0, 0, 1, 0, 0, 0, 1";

class HostileInputTest : public test::TempDirTest {};

TEST_F(HostileInputTest, IdsPastAnIntAreErrorsNotWrapped) {
  write_text(path("gt.json"), gt_with(kIdentity, "4294967297"));
  test::expect_error([&] { bop::read_scene_gt(path("gt.json")); }, {"gt.json", "obj_id", "4294967297", "outside"});
  write_text(path("gt.json"), gt_with(kIdentity, "1e300"));
  test::expect_error([&] { bop::read_scene_gt(path("gt.json")); }, {"gt.json", "obj_id", "64-bit integer range"});
  write_text(path("gt.json"), gt_with(kIdentity, "-3"));
  test::expect_error([&] { bop::read_scene_gt(path("gt.json")); }, {"gt.json", "obj_id", "outside"});
  write_text(path("gt.json"), gt_with(kIdentity, "7"));
  EXPECT_EQ(bop::read_scene_gt(path("gt.json")).at(0).at(0).obj_id, 7);

  const std::string row = ",1,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,-1\n";
  write_text(path("r.csv"), "4294967296" + row);
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:1:", "scene_id", "outside"});
  write_text(path("r.csv"), "99999999999999999999" + row);
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv:1:", "scene_id", "64-bit"});
  write_text(path("r.csv"), "12" + row);
  EXPECT_EQ(bop::read_results_csv(path("r.csv")).at(0).scene_id, 12);
}

TEST_F(HostileInputTest, RotationsAreCheckedWhereTheyEnter) {
  // Zero, scaled and reflected matrices are errors naming the file, the line and the key.
  for (const std::string& bad : {std::string("0, 0, 0, 0, 0, 0, 0, 0, 0"), std::string("2, 0, 0, 0, 2, 0, 0, 0, 2"),
                                 std::string("-1, 0, 0, 0, 1, 0, 0, 0, 1")}) {
    write_text(path("gt.json"), gt_with(bad, "1"));
    test::expect_error([&] { bop::read_scene_gt(path("gt.json")); },
                       {"gt.json", "line 2", "/0/0/cam_R_m2c", "not a rotation"});
  }
  // Four decimals, as many tools write, are taken as they are.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  auto digits = [&](const Eigen::Matrix3d& M, const char* format) {
    std::string s;
    for (int i = 0; i < 9; ++i) s += fmt::format(fmt::runtime(format), M(i / 3, i % 3)) + (i < 8 ? ", " : "");
    return s;
  };
  write_text(path("gt.json"), gt_with(digits(R, "{:.4f}"), "1"));
  const Eigen::Matrix3d four = bop::read_scene_gt(path("gt.json")).at(0).at(0).R_m2c;
  EXPECT_NEAR(four(0, 1), std::round(R(0, 1) * 1e4) / 1e4, 1e-12);  // unchanged
  // Two decimals are off by up to ~1e-2: replaced by the nearest rotation.
  write_text(path("gt.json"), gt_with(digits(R, "{:.2f}"), "1"));
  const Eigen::Matrix3d two = bop::read_scene_gt(path("gt.json")).at(0).at(0).R_m2c;
  EXPECT_LT((two.transpose() * two - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(two.determinant(), 1.0, 1e-12);
  EXPECT_LT((two - R).cwiseAbs().maxCoeff(), 1e-2);

  write_text(path("r.csv"), "1,1,1,1.0,1 0 0 0 1 0 0 0 0.5,0 0 500,-1\n");
  test::expect_error([&] { bop::read_results_csv(path("r.csv")); }, {"r.csv", "line 1", "column R", "not a rotation"});
}

TEST_F(HostileInputTest, CameraMatricesAndDiametersAreChecked) {
  write_text(path("camera.json"), "{\n  \"0\": {\"cam_K\": [0, 0, 0, 0, 0, 0, 0, 0, 0], \"depth_scale\": 1.0}\n}\n");
  test::expect_error([&] { bop::read_scene_camera(path("camera.json")); },
                     {"camera.json", "/0/cam_K", "not a camera matrix"});
  write_text(path("camera.json"),
             "{\n  \"0\": {\"cam_K\": [500, 0, 320, 0, 500, 240, 0, 0, 1], \"depth_scale\": 1.0, \"cam_R_w2c\": [" +
                 std::string("3, 0, 0, 0, 1, 0, 0, 0, 1") + "], \"cam_t_w2c\": [0, 0, 0]}\n}\n");
  test::expect_error([&] { bop::read_scene_camera(path("camera.json")); },
                     {"camera.json", "/0/cam_R_w2c", "not a rotation"});
  const std::string info =
      "{\n  \"1\": {\"diameter\": D, \"min_x\": -1, \"min_y\": -1, \"min_z\": -1, \"size_x\": 2, "
      "\"size_y\": 2, \"size_z\": 2}\n}\n";
  for (const std::string& d : {std::string("1e308"), std::string("0"), std::string("-5")}) {
    write_text(path("models_info.json"), std::regex_replace(info, std::regex("D"), d));
    test::expect_error([&] { bop::read_models_info(path("models_info.json")); },
                       {"models_info.json", "/1/diameter", "outside"});
  }
  write_text(path("models_info.json"), std::regex_replace(info, std::regex("D"), "1e400"));
  test::expect_error([&] { bop::read_models_info(path("models_info.json")); }, {"models_info.json:2", "1e400"});
}

TEST_F(HostileInputTest, AnEmptyEventFileIsAnError) {
  write_text(path("events.txt"), "");
  std::vector<event_camera::StampedPose> gt(2);
  gt[0].t_s = 0.1, gt[1].t_s = 0.2;
  gt[0].q = gt[1].q = Eigen::Quaterniond::Identity();
  data::EventImageConfig config;
  test::expect_error(
      [&] { data::for_each_event_image(path("events.txt"), gt, config, [](const data::EventImageSample&) {}); },
      {"events.txt", "no events"});
}

TEST_F(HostileInputTest, AnAbandonedTextWriterLeavesTheOldFileWhole) {
  write_text(path("out.csv"), "old contents\n");
  try {
    data::TextWriter out(path("out.csv"));
    out.text("new ").integer(1);
    out.real(std::nan(""));  // refused: the writer is abandoned
    out.close();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("out.csv"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read_text(path("out.csv")), "old contents\n");
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir_)) files += entry.is_regular_file();
  EXPECT_EQ(files, 1u);  // no temporary left
  {
    data::TextWriter out(path("out.csv"));
    out.text("new ").integer(2).ch('\n');
    out.close();
  }
  EXPECT_EQ(read_text(path("out.csv")), "new 2\n");
}

}  // namespace
}  // namespace vkp
