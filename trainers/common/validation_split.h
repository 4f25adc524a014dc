#pragma once
// The validation split the trainers select on (issue 28: select on validation, report the test split once). It is
// carved out of the training data in chunks of consecutive frames of a sequence (a BOP scene, a walk, an event
// stream), so that the near-duplicate neighbours of a validation frame are not training frames (every n-th frame
// would leave each one's neighbours in training); training never uses the frames carved out.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace vkp {

struct ValidationCarve {
  double fraction = 0.15;  // of the training frames, held out in whole chunks; 0: no validation split
  int chunk = 10;          // consecutive frames per chunk
};

// A frame: its sequence (scene) and its place in that sequence. Items that share both (the instances of one
// image) are one frame and fall on one side.
struct SequenceFrame {
  int sequence = 0;
  int64_t position = 0;
};

// Which items the validation split takes. Each sequence's frames, in position order, are cut into chunks of
// min(carve.chunk, round(fraction x frames)) consecutive frames (at least one; a sequence's last chunk may be
// shorter), and round(fraction x frames / chunk length) of all the chunks (at least one, never all), evenly spaced
// over the sequences in order, are held out. Deterministic. An Error when there is a single chunk or the fraction
// is not in [0, 1); all false for fraction 0.
std::vector<bool> carve_validation_chunks(const std::vector<SequenceFrame>& items, const ValidationCarve& carve);

// At most `count` of `items`, evenly spread over them in order (all of them when count is 0 or not fewer).
template <typename T>
std::vector<T> evenly_spread(std::vector<T> items, size_t count) {
  if (count == 0 || items.size() <= count) return items;
  std::vector<T> out;
  out.reserve(count);
  for (size_t k = 0; k < count; ++k) out.push_back(std::move(items[k * items.size() / count]));
  return out;
}

}  // namespace vkp
