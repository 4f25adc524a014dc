// SP-LSTM event images checked pixel by pixel on hand-made event streams, resizing, and the random and novel
// splits of the event-camera pose paper.
#include "data/event_image.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "test_support.h"

namespace vkp {
namespace {

namespace ec = event_camera;

using EventImageTest = test::TempDirTest;

data::EventImageConfig tiny(int channels = 1) {
  data::EventImageConfig c;
  c.sensor_width = c.out_width = 4;
  c.sensor_height = c.out_height = 3;
  c.out_channels = channels;
  return c;
}

ec::StampedPose pose_at(double t) { return {t, {t, 2 * t, 3 * t}, Eigen::Quaterniond(2, 0, 0, 0)}; }

TEST_F(EventImageTest, OneImagePerPoseFromTheEventsSinceThePrevious) {
  ec::write_events(path("events.txt"), {
                                           {0.5, 0, 0, 1},
                                           {0.8, 0, 0, 0},  // same pixel later: the latest polarity wins
                                           {1.0, 1, 1, 1},  // at t_0 exactly: still the first window
                                           {1.5, 2, 2, 1},
                                           {2.5, 3, 0, 0},
                                           {3.5, 3, 2, 1},  // after the last pose: unused
                                       });
  std::vector<data::EventImageSample> samples;
  const size_t n = data::for_each_event_image(path("events.txt"), {pose_at(1), pose_at(2), pose_at(3)}, tiny(),
                                              [&](const data::EventImageSample& s) { samples.push_back(s); });
  ASSERT_EQ(n, 3u);
  ASSERT_EQ(samples.size(), 3u);
  auto expect_image = [](const data::ImageF32& image, std::vector<float> expected) {
    ASSERT_EQ(image.pixels.size(), expected.size());
    for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(image.pixels[i], expected[i]) << "pixel " << i;
  };
  const float g = 0.5f;
  expect_image(samples[0].image, {0, g, g, g, /**/ g, 1, g, g, /**/ g, g, g, g});
  expect_image(samples[1].image, {g, g, g, g, /**/ g, g, g, g, /**/ g, g, 1, g});
  expect_image(samples[2].image, {g, g, g, 0, /**/ g, g, g, g, /**/ g, g, g, g});
  EXPECT_EQ(samples[0].event_count, 3u);
  EXPECT_EQ(samples[1].event_count, 1u);
  EXPECT_EQ(samples[2].event_count, 1u);
  EXPECT_EQ(samples[1].index, 1u);
  EXPECT_DOUBLE_EQ(samples[1].t_s, 2.0);
  // Label [px py pz qx qy qz qw], quaternion normalised.
  EXPECT_EQ(samples[1].label, (std::array<float, 7>{2, 4, 6, 0, 0, 0, 1}));
}

TEST_F(EventImageTest, EventsOutsideTheSensorAreErrors) {
  ec::write_events(path("events.txt"), {{0.1, 1, 1, 1}, {0.2, 4, 0, 1}});
  test::expect_error(
      [&] {
        data::for_each_event_image(path("events.txt"), {pose_at(1)}, tiny(), [](const data::EventImageSample&) {});
      },
      {"events.txt:2:", "(4, 0)", "outside the 4x3 sensor"});
  test::expect_error(
      [&] {
        data::for_each_event_image(path("events.txt"), {pose_at(2), pose_at(1)}, tiny(),
                                   [](const data::EventImageSample&) {});
      },
      {"ground-truth timestamps go backwards", "pose 1"});
}

TEST_F(EventImageTest, ResizeReplicatesChannelsAndKeepsTheRange) {
  data::EventImageConfig c = tiny(3);
  c.sensor_width = c.sensor_height = 2;
  c.out_width = c.out_height = 4;
  c.resize = data::EventImageConfig::Resize::Nearest;
  const data::ImageF32 sensor = data::event_image({{0.1, 1, 0, 1}, {0.2, 0, 1, 0}}, c);
  EXPECT_EQ(sensor.pixels, (std::vector<float>{0.5f, 1.0f, 0.0f, 0.5f}));
  const data::ImageF32 out = data::resize_event_image(sensor, c);
  ASSERT_EQ(out.width, 4);
  ASSERT_EQ(out.channels, 3);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x)
      for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(out.at(x, y, ch), sensor.at(x / 2, y / 2)) << x << "," << y;

  data::EventImageConfig paper;  // 240x180 -> 224x224x3, bilinear
  const data::ImageF32 grey = data::resize_event_image(data::event_image({}, paper), paper);
  EXPECT_EQ(grey.width, 224);
  EXPECT_EQ(grey.height, 224);
  for (float v : grey.pixels) ASSERT_NEAR(v, 0.5f, 1e-6);
  const data::ImageF32 busy =
      data::resize_event_image(data::event_image({{0, 10, 10, 1}, {0, 200, 170, 0}}, paper), paper);
  EXPECT_EQ(*std::max_element(busy.pixels.begin(), busy.pixels.end()) > 0.5f, true);
  EXPECT_EQ(*std::min_element(busy.pixels.begin(), busy.pixels.end()) < 0.5f, true);
  for (float v : busy.pixels) ASSERT_TRUE(v >= 0.0f && v <= 1.0f);
}

TEST(EventImageSplit, NovelSplitIsFirstSeventyPercent) {
  const data::Split s = data::novel_split(10);
  EXPECT_EQ(s.train, (std::vector<size_t>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(s.test, (std::vector<size_t>{7, 8, 9}));
  EXPECT_EQ(data::novel_split(3).train.size(), 2u);  // round(2.1)
  EXPECT_TRUE(data::novel_split(0).train.empty());
}

TEST(EventImageSplit, RandomSplitIsASeededPartition) {
  const size_t n = 1000;
  const data::Split a = data::random_split(n, 7), b = data::random_split(n, 7), c = data::random_split(n, 8);
  EXPECT_EQ(a.train.size(), 700u);
  EXPECT_EQ(a.test.size(), 300u);
  EXPECT_EQ(a.train, b.train);  // same seed, same split
  EXPECT_NE(a.train, c.train);
  EXPECT_TRUE(std::is_sorted(a.train.begin(), a.train.end()));
  std::set<size_t> all(a.train.begin(), a.train.end());
  all.insert(a.test.begin(), a.test.end());
  EXPECT_EQ(all.size(), n);  // disjoint and complete
  EXPECT_EQ(*all.rbegin(), n - 1);
  // Not the novel split: test samples come from the whole sequence (about 30% of the first half).
  const size_t early_tests = size_t(std::count_if(a.test.begin(), a.test.end(), [](size_t i) { return i < 500; }));
  EXPECT_GT(early_tests, 100u);
  EXPECT_LT(early_tests, 200u);
  test::expect_error([] { data::random_split(10, 1, 1.5); }, {"train fraction 1.5"});
}

}  // namespace
}  // namespace vkp
