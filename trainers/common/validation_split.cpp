#include "trainers/common/validation_split.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "runtime/error.h"

namespace vkp {

std::vector<bool> carve_validation_chunks(const std::vector<SequenceFrame>& items, const ValidationCarve& carve) {
  if (!(carve.fraction >= 0 && carve.fraction < 1))
    fail("validation split: fraction {} is not in [0, 1)", carve.fraction);
  if (carve.chunk < 1) fail("validation split: chunks of {} frames; at least 1", carve.chunk);
  std::vector<bool> held(items.size(), false);
  if (carve.fraction == 0 || items.empty()) return held;

  // The distinct frames, by sequence then position, and each frame's chunk.
  std::map<std::pair<int, int64_t>, size_t> chunk_of;
  for (const SequenceFrame& f : items) chunk_of.emplace(std::pair{f.sequence, f.position}, 0);
  const double frames = double(chunk_of.size());
  const int64_t length =
      std::clamp<int64_t>(carve.chunk, 1, std::max<int64_t>(1, std::llround(carve.fraction * frames)));
  size_t chunks = 0;
  int sequence = 0;
  int64_t in_chunk = length;
  for (auto& [frame, chunk] : chunk_of) {
    if (frame.first != sequence || in_chunk == length) {  // a new sequence starts a new chunk
      ++chunks;
      in_chunk = 0;
      sequence = frame.first;
    }
    chunk = chunks - 1;
    ++in_chunk;
  }
  if (chunks < 2)
    fail("validation split: {} frame(s) make one chunk of {}; nothing would be left to train on", chunk_of.size(),
         length);
  const size_t wanted = std::max<size_t>(1, size_t(std::llround(carve.fraction * frames / double(length))));
  const size_t count = std::min(wanted, chunks - 1);
  std::vector<bool> held_chunk(chunks, false);
  for (size_t k = 0; k < count; ++k) held_chunk[size_t((double(k) + 0.5) * double(chunks) / double(count))] = true;
  for (size_t i = 0; i < items.size(); ++i) held[i] = held_chunk[chunk_of.at({items[i].sequence, items[i].position})];
  return held;
}

}  // namespace vkp
