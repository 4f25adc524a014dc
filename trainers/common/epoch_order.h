#pragma once
// Sample indices in a freshly shuffled order each epoch, and a rank's share of each global batch in a data-parallel
// job. Every rank draws the same global order (the same seed); rank r of N takes the samples at positions r, r + N,
// r + 2N, ... of each global batch, so the ranks' shares are disjoint and together they are the batch a single
// process would train on: the epoch boundaries are the same on every rank, and a checkpoint resumes on any number
// of ranks that divides the global batch.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "runtime/random.h"

namespace vkp {

class EpochOrder {
 public:
  // `stream` names the random stream and the checkpoint keys ("mlp.order" -> "mlp.order.rng", ...).
  EpochOrder(int samples, uint64_t seed, const std::string& stream);

  int next();
  // The next `global_batch` samples of the order, of which this rank's share (global_batch / ranks of them).
  std::vector<int> next_shard(int global_batch, int rank, int ranks);
  uint64_t epochs_started() const { return epochs_; }

  // The whole state: the RNG's state before the current epoch's shuffle, the epoch count and the position in it.
  std::map<std::string, std::string> state() const;
  // `path` names the checkpoint in errors.
  void restore(const std::map<std::string, std::string>& state, const std::string& path);

 private:
  void start_epoch();

  std::string stream_;
  Rng rng_;
  std::vector<int> order_;
  size_t cursor_;
  uint64_t epochs_ = 0;
  uint64_t epoch_rng_state_ = 0;
};

}  // namespace vkp
