#include "trainers/common/sharded_eval.h"

#include "runtime/distributed.h"
#include "runtime/error.h"

namespace vkp {

std::vector<std::vector<float>> sharded_batches(size_t batches, const std::string& what,
                                                const std::function<std::vector<float>(size_t batch)>& run) {
  World& world = World::get();
  const size_t ranks = size_t(world.size()), rank = size_t(world.rank());
  std::vector<std::vector<float>> out(batches);
  if (ranks == 1) {
    for (size_t k = 0; k < batches; ++k) out[k] = run(k);
    return out;
  }
  // This rank's batches, each as its length then its values; every rank's, in rank order, from the all-gather.
  std::vector<float> mine;
  for (size_t k = rank; k < batches; k += ranks) {
    const std::vector<float> values = run(k);
    mine.push_back(float(values.size()));  // exact: an evaluation batch's outputs number far below 2^24
    mine.insert(mine.end(), values.begin(), values.end());
  }
  const std::vector<float> all = world.all_gather(mine, "gathering the " + what);
  size_t at = 0;
  for (size_t r = 0; r < ranks; ++r)
    for (size_t k = r; k < batches; k += ranks) {
      if (at >= all.size()) fail("{}: the ranks' outputs end early (batch {} of {})", what, k, batches);
      const size_t n = size_t(all[at++]);
      if (at + n > all.size()) fail("{}: batch {}'s outputs run past what the ranks sent", what, k);
      out[k].assign(all.begin() + std::ptrdiff_t(at), all.begin() + std::ptrdiff_t(at + n));
      at += n;
    }
  return out;
}

}  // namespace vkp
