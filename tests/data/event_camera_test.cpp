// Event Camera Dataset readers on fixture files in the real format, their errors on malformed lines, writer ->
// reader round trips of all five files, and events.txt of 10 million lines streamed in bounded memory.
#include "data/event_camera.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>

#include "test_support.h"

namespace vkp {
namespace {

using test::write_text;

namespace ec = event_camera;

// Lines in the layout of shapes_6dof (values made up).
const char* kEvents =
    "0.000000000 33 39 1\n"
    "0.000011001 158 145 1\n"
    "0.000050000 88 143 0\n";
const char* kGroundtruth =
    "1.4366580000 1.9440580000 0.8316490000 1.3847640000 -0.1315470000 0.6237000000 -0.7537960000 0.1539330000\n"
    "1.4466680000 1.9441720000 0.8316860000 1.3847350000 -0.1315980000 0.6236840000 -0.7537620000 0.1541190000\n";
const char* kImages =
    "0.000000000 images/frame_00000000.png\n"
    "0.044245000 images/frame_00000001.png\n";
const char* kImu =
    "0.003811000 0.418 0.042 -9.743 0.003 -0.012 0.004\n"
    "0.004811000 0.421 0.038 -9.741 0.002 -0.011 0.005\n";
const char* kCalib = "335.419 335.353 129.925 99.186 -0.1386 0.0934 -0.0003 0.0002 0.0\n";

using EventCameraTest = test::TempDirTest;

TEST_F(EventCameraTest, ReadsTheFiveFiles) {
  write_text(path("events.txt"), kEvents);
  write_text(path("groundtruth.txt"), kGroundtruth);
  write_text(path("images.txt"), kImages);
  write_text(path("imu.txt"), kImu);
  write_text(path("calib.txt"), kCalib);
  std::vector<ec::Event> events;
  EXPECT_EQ(ec::for_each_event(path("events.txt"), [&](const ec::Event& e) { events.push_back(e); }), 3u);
  ASSERT_EQ(events.size(), 3u);
  EXPECT_DOUBLE_EQ(events[1].t_s, 0.000011001);
  EXPECT_EQ(events[1].x, 158);
  EXPECT_EQ(events[1].y, 145);
  EXPECT_EQ(events[1].polarity, 1);
  EXPECT_EQ(events[2].polarity, 0);

  const auto gt = ec::read_groundtruth(path("groundtruth.txt"));
  ASSERT_EQ(gt.size(), 2u);
  EXPECT_DOUBLE_EQ(gt[0].t_s, 1.436658);
  EXPECT_DOUBLE_EQ(gt[0].p_m.y(), 0.831649);
  EXPECT_DOUBLE_EQ(gt[0].q.x(), -0.131547);  // qx qy qz qw: w last in the file
  EXPECT_DOUBLE_EQ(gt[0].q.w(), 0.153933);

  const auto images = ec::read_images(path("images.txt"));
  ASSERT_EQ(images.size(), 2u);
  EXPECT_EQ(images[1].path, "images/frame_00000001.png");
  EXPECT_DOUBLE_EQ(images[1].t_s, 0.044245);
  const auto imu = ec::read_imu(path("imu.txt"));
  ASSERT_EQ(imu.size(), 2u);
  EXPECT_DOUBLE_EQ(imu[0].accel.z(), -9.743);
  EXPECT_DOUBLE_EQ(imu[1].gyro.z(), 0.005);
  const ec::Calibration c = ec::read_calib(path("calib.txt"));
  EXPECT_DOUBLE_EQ(c.fx, 335.419);
  EXPECT_DOUBLE_EQ(c.cy, 99.186);
  EXPECT_DOUBLE_EQ(c.p1, -0.0003);
  EXPECT_DOUBLE_EQ(c.k3, 0.0);
}

TEST_F(EventCameraTest, MalformedLinesNameFileAndLine) {
  const std::string e = path("events.txt");
  write_text(e, "0.000000000 33 39 1\n0.000011001 158 145\n");
  test::expect_error([&] { ec::for_each_event(e, [](const ec::Event&) {}); },
                     {"events.txt:2:", "3 fields, expected 4 (timestamp x y polarity)", "truncated line"});
  write_text(e, "0.000000000 33 39 1\nnan 158 145 1\n");
  test::expect_error([&] { ec::for_each_event(e, [](const ec::Event&) {}); }, {"events.txt:2:", "timestamp", "NaN"});
  write_text(e, "0.000000000 33 39 1\n0.1 15.5 145 1\n");
  test::expect_error([&] { ec::for_each_event(e, [](const ec::Event&) {}); },
                     {"events.txt:2:", "x \"15.5\"", "integer"});
  write_text(e, "0.5 33 39 1\n0.4 158 145 1\n");
  test::expect_error([&] { ec::for_each_event(e, [](const ec::Event&) {}); }, {"events.txt:2:", "backwards"});
  write_text(e, "0.5 33 39 2\n");
  test::expect_error([&] { ec::for_each_event(e, [](const ec::Event&) {}); }, {"events.txt:1:", "polarity"});

  const std::string g = path("groundtruth.txt");
  write_text(g, std::string(kGroundtruth) + "1.45 1.9 0.8 1.3 -0.13 0.62 -0.75 NaN\n");
  test::expect_error([&] { ec::read_groundtruth(g); }, {"groundtruth.txt:3:", "qw \"NaN\"", "NaN"});
  write_text(g, std::string(kGroundtruth) + "1.45 1.9 0.8 1.3 -0.13 0.62\n");
  test::expect_error([&] { ec::read_groundtruth(g); }, {"groundtruth.txt:3:", "6 fields, expected 8", "truncated"});
  write_text(path("calib.txt"), "335.419 335.353 129.925 99.186 -0.1386 0.0934 -0.0003 0.0002\n");
  test::expect_error([&] { ec::read_calib(path("calib.txt")); }, {"calib.txt:1:", "8 fields, expected 9"});
  write_text(path("calib.txt"), "");
  test::expect_error([&] { ec::read_calib(path("calib.txt")); }, {"calib.txt", "no calibration line"});
  write_text(path("imu.txt"), "0.1 0.4 0.04 -9.7 0.003 -0.012 inf\n");
  test::expect_error([&] { ec::read_imu(path("imu.txt")); }, {"imu.txt:1:", "gz", "infinite"});
  write_text(path("images.txt"), "0.1\n");
  test::expect_error([&] { ec::read_images(path("images.txt")); }, {"images.txt:1:", "1 fields, expected 2"});
  test::expect_error([&] { ec::read_images(path("none.txt")); }, {"none.txt", "cannot open"});
}

TEST_F(EventCameraTest, WritersRoundTrip) {
  const std::vector<ec::Event> events = {{0.0, 0, 0, 1}, {0.000123456, 239, 179, 0}, {12.5, 17, 3, 1}};
  ec::write_events(path("events.txt"), events);
  ec::EventReader reader(path("events.txt"));
  std::vector<ec::Event> back;
  ASSERT_TRUE(reader.read(back, 10));
  ASSERT_EQ(back.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(back[i].t_s, events[i].t_s);
    EXPECT_EQ(back[i].x, events[i].x);
    EXPECT_EQ(back[i].y, events[i].y);
    EXPECT_EQ(back[i].polarity, events[i].polarity);
  }
  std::ifstream in(path("events.txt"));
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "0.000000000 0 0 1");  // the dataset's own layout

  const std::vector<ec::StampedPose> poses = {
      {0.25, {0.1, -0.2, 1.5}, Eigen::Quaterniond(0.9, 0.1, -0.3, 0.2)},
      {0.5, {1.0 / 3.0, 2.0 / 7.0, -1e-5}, Eigen::Quaterniond(0.1, 0.7, 0.1, -0.7)}};
  ec::write_groundtruth(path("groundtruth.txt"), poses);
  const auto gt = ec::read_groundtruth(path("groundtruth.txt"));
  ASSERT_EQ(gt.size(), 2u);
  EXPECT_EQ(gt[1].p_m, poses[1].p_m);  // shortest round-trip formatting: exact
  EXPECT_EQ(gt[1].q.coeffs(), poses[1].q.coeffs());
  EXPECT_DOUBLE_EQ(gt[0].t_s, 0.25);

  ec::write_images(path("images.txt"), {{0.0, "images/frame_00000000.png"}, {0.05, "images/frame_00000001.png"}});
  EXPECT_EQ(ec::read_images(path("images.txt"))[1].path, "images/frame_00000001.png");
  ec::write_imu(path("imu.txt"), {{0.001, {0.1, 0.2, -9.81}, {0.01, -0.02, 0.03}}});
  const auto imu = ec::read_imu(path("imu.txt"));
  EXPECT_EQ(imu[0].accel, Eigen::Vector3d(0.1, 0.2, -9.81));
  EXPECT_EQ(imu[0].gyro, Eigen::Vector3d(0.01, -0.02, 0.03));
  const ec::Calibration calib{335.419, 335.353, 129.925, 99.186, -0.1386, 0.0934, -0.0003, 0.0002, 0.0};
  ec::write_calib(path("calib.txt"), calib);
  const ec::Calibration cb = ec::read_calib(path("calib.txt"));
  EXPECT_EQ(cb.fx, calib.fx);
  EXPECT_EQ(cb.p2, calib.p2);
}

// Resident memory in kB from /proc/self/status.
long resident_kb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

TEST_F(EventCameraTest, TenMillionEventsStreamInBoundedMemory) {
  constexpr size_t kEvents = 10'000'000;
  uint64_t written_checksum = 0;
  {
    ec::EventWriter out(path("events.txt"));
    for (size_t i = 0; i < kEvents; ++i) {
      const ec::Event e{double(i) * 1e-6, uint16_t(i % 240), uint16_t((i / 240) % 180), uint8_t((i * 7) % 3 == 0)};
      written_checksum += e.x * 3u + e.y * 5u + e.polarity;
      out.write(e);
    }
    out.close();
  }
  EXPECT_GT(std::filesystem::file_size(path("events.txt")), 150'000'000u);  // ~200 MB on disk
  const long before_kb = resident_kb();
  ASSERT_GT(before_kb, 0);
  long peak_kb = before_kb;
  uint64_t read_checksum = 0;
  double last_t = -1;
  const size_t n = ec::for_each_event(path("events.txt"), [&](const ec::Event& e) {
    read_checksum += e.x * 3u + e.y * 5u + e.polarity;
    last_t = e.t_s;
    if ((e.x == 0 && e.y == 0)) peak_kb = std::max(peak_kb, resident_kb());  // every 43,200 events
  });
  peak_kb = std::max(peak_kb, resident_kb());
  EXPECT_EQ(n, kEvents);
  EXPECT_EQ(read_checksum, written_checksum);
  EXPECT_DOUBLE_EQ(last_t, 9.999999);
  // The reader holds a 1 MiB buffer; the file is 200 times that.
  EXPECT_LT(peak_kb - before_kb, 8 * 1024) << "resident memory grew from " << before_kb << " kB to " << peak_kb;
}

}  // namespace
}  // namespace vkp
