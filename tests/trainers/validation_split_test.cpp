// The validation split the trainers select on (trainers/common/validation_split.h): chunks of consecutive frames of
// each sequence, the share asked for, disjoint from what trains, spread over the sequences, and refused when nothing
// would be left to train on.
#include "trainers/common/validation_split.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "test_support.h"

namespace vkp::test {
namespace {

std::vector<SequenceFrame> frames(const std::vector<int>& lengths) {
  std::vector<SequenceFrame> out;
  for (size_t s = 0; s < lengths.size(); ++s)
    for (int p = 0; p < lengths[s]; ++p) out.push_back({int(s), 100 + 2 * p});  // positions need not be 0, 1, ...
  return out;
}

TEST(ValidationSplit, HoldsOutEvenlySpacedChunksOfConsecutiveFrames) {
  const std::vector<SequenceFrame> f = frames({60, 60, 60});
  const std::vector<bool> held = carve_validation_chunks(f, {.fraction = 0.15, .chunk = 10});
  ASSERT_EQ(held.size(), f.size());
  // 180 frames in 18 chunks of 10: round(0.15 x 18) = 3 chunks, one per sequence here.
  std::map<int, std::vector<int64_t>> by_sequence;
  for (size_t i = 0; i < f.size(); ++i)
    if (held[i]) by_sequence[f[i].sequence].push_back(f[i].position);
  ASSERT_EQ(by_sequence.size(), 3u);
  for (const auto& [sequence, positions] : by_sequence) {
    ASSERT_EQ(positions.size(), 10u) << "sequence " << sequence;
    for (size_t k = 1; k < positions.size(); ++k) EXPECT_EQ(positions[k], positions[k - 1] + 2);  // consecutive
    EXPECT_EQ((positions.front() - 100) / 2 % 10, 0) << "a chunk starts on a chunk boundary";
  }
  // Deterministic.
  EXPECT_EQ(carve_validation_chunks(f, {.fraction = 0.15, .chunk = 10}), held);
}

TEST(ValidationSplit, ShortSequencesGetShorterChunksAndSomethingAlwaysTrains) {
  // 6 frames: a chunk of round(0.15 x 6) = 1 frame, one chunk held out.
  std::vector<bool> held = carve_validation_chunks(frames({6}), {.fraction = 0.15, .chunk = 10});
  EXPECT_EQ(std::count(held.begin(), held.end(), true), 1);
  // A large fraction still leaves one chunk to train on.
  held = carve_validation_chunks(frames({4}), {.fraction = 0.8, .chunk = 1});
  EXPECT_EQ(std::count(held.begin(), held.end(), true), 3);
  // Fraction 0: no validation.
  held = carve_validation_chunks(frames({6}), {.fraction = 0, .chunk = 10});
  EXPECT_EQ(std::count(held.begin(), held.end(), true), 0);
  expect_error([] { carve_validation_chunks(frames({1}), {}); }, {"one chunk", "nothing would be left"});
  expect_error([] { carve_validation_chunks(frames({8}), {.fraction = 1.0, .chunk = 2}); }, {"fraction 1"});
  expect_error([] { carve_validation_chunks(frames({8}), {.fraction = 0.2, .chunk = 0}); }, {"chunks of 0"});
}

TEST(ValidationSplit, ItemsOfOneFrameFallOnOneSide) {
  // Two instances per image (the same sequence and position): both or neither validate.
  std::vector<SequenceFrame> f;
  for (int p = 0; p < 40; ++p) f.push_back({3, p}), f.push_back({3, p});
  const std::vector<bool> held = carve_validation_chunks(f, {.fraction = 0.25, .chunk = 5});
  std::set<int64_t> held_frames;
  for (size_t i = 0; i < f.size(); i += 2) {
    EXPECT_EQ(held[i], held[i + 1]) << "frame " << f[i].position;
    if (held[i]) held_frames.insert(f[i].position);
  }
  EXPECT_EQ(held_frames.size(), 10u);  // 40 frames in chunks of 5: round(0.25 x 8) = 2 chunks
}

TEST(ValidationSplit, EvenlySpreadKeepsOrderAndCount) {
  EXPECT_EQ(evenly_spread(std::vector<int>{0, 1, 2, 3, 4, 5, 6, 7}, 4), (std::vector<int>{0, 2, 4, 6}));
  EXPECT_EQ(evenly_spread(std::vector<int>{0, 1, 2}, 0), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(evenly_spread(std::vector<int>{0, 1, 2}, 5), (std::vector<int>{0, 1, 2}));
}

}  // namespace
}  // namespace vkp::test
