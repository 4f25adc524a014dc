// Cambridge Landmarks dataset_*.txt: the real layout (three header lines, w-first quaternions), malformed lines
// named by file and line, and a writer -> reader round trip.
#include "data/cambridge.h"

#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"

namespace vkp {
namespace {

using test::write_text;

const char* kHeader = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n";
const char* kRows =
    "seq13/frame00158.png 25.317314 -0.228082 54.493720 0.374564 0.002123 0.915022 -0.149782\n"
    "seq13/frame00159.png 25.326717 -0.223367 54.479808 0.374575 0.002098 0.915021 -0.149740\n";

using CambridgeTest = test::TempDirTest;

TEST_F(CambridgeTest, ReadsTheRealLayout) {
  write_text(path("dataset_train.txt"), std::string(kHeader) + kRows);
  const auto frames = cambridge::read_frames(path("dataset_train.txt"));
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].image, "seq13/frame00158.png");
  EXPECT_DOUBLE_EQ(frames[0].position_m.x(), 25.317314);
  EXPECT_DOUBLE_EQ(frames[0].position_m.z(), 54.493720);
  EXPECT_DOUBLE_EQ(frames[0].q.w(), 0.374564);  // W first in the file
  EXPECT_DOUBLE_EQ(frames[0].q.x(), 0.002123);
  EXPECT_DOUBLE_EQ(frames[1].q.z(), -0.149740);
}

TEST_F(CambridgeTest, MalformedLinesNameFileAndLine) {
  const std::string p = path("dataset_test.txt");
  write_text(p, std::string(kHeader) + kRows + "seq13/frame00160.png 25.3 -0.2 54.4 0.37 0.002 0.91\n");
  test::expect_error([&] { cambridge::read_frames(p); },
                     {"dataset_test.txt:6:", "7 fields, expected 8 (image X Y Z W P Q R)", "truncated"});
  write_text(p, std::string(kHeader) + "seq1/a.png 1 2 nan 1 0 0 0\n");
  test::expect_error([&] { cambridge::read_frames(p); }, {"dataset_test.txt:4:", "Z \"nan\"", "NaN"});
  write_text(p, std::string(kHeader) + "seq1/a.png 1 2 3 0 0 0 0\n");
  test::expect_error([&] { cambridge::read_frames(p); }, {"dataset_test.txt:4:", "zero length"});
  write_text(p, "");
  test::expect_error([&] { cambridge::read_frames(p); }, {"dataset_test.txt", "empty file"});
}

TEST_F(CambridgeTest, WriterRoundTrips) {
  const std::vector<cambridge::Frame> frames = {
      {"seq1/frame00001.png", {1.0 / 3.0, -2.5, 100.125}, Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5)},
      {"seq2/frame00042.png", {0, 0, 0}, Eigen::Quaterniond(1, 0, 0, 0)}};
  cambridge::write_frames(path("dataset_train.txt"), frames);
  const auto back = cambridge::read_frames(path("dataset_train.txt"));
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].image, frames[0].image);
  EXPECT_EQ(back[0].position_m, frames[0].position_m);
  EXPECT_EQ(back[0].q.coeffs(), frames[0].q.coeffs());
  std::ifstream in(path("dataset_train.txt"));
  std::string l1, l2, l3;
  std::getline(in, l1), std::getline(in, l2), std::getline(in, l3);
  EXPECT_EQ(l1, "Visual Landmark Dataset V1");
  EXPECT_EQ(l3, "");
}

}  // namespace
}  // namespace vkp
