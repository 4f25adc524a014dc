#include "trainers/common/epoch_order.h"

#include <charconv>
#include <numeric>

#include "runtime/error.h"

namespace vkp {

EpochOrder::EpochOrder(int samples, uint64_t seed, const std::string& stream)
    : stream_(stream), rng_(seed, stream), order_(size_t(samples)), cursor_(order_.size()) {}

int EpochOrder::next() {
  if (cursor_ == order_.size()) start_epoch();
  return order_[cursor_++];
}

std::vector<int> EpochOrder::next_shard(int global_batch, int rank, int ranks) {
  if (ranks <= 0 || rank < 0 || rank >= ranks || global_batch % ranks != 0)
    fail("{}: rank {} of {} cannot take a share of a global batch of {}", stream_, rank, ranks, global_batch);
  std::vector<int> mine;
  mine.reserve(size_t(global_batch / ranks));
  for (int b = 0; b < global_batch; ++b) {
    int sample = next();
    if (b % ranks == rank) mine.push_back(sample);
  }
  return mine;
}

std::map<std::string, std::string> EpochOrder::state() const {
  return {{stream_ + ".rng", std::to_string(epoch_rng_state_)},
          {stream_ + ".epoch", std::to_string(epochs_)},
          {stream_ + ".cursor", std::to_string(cursor_)}};
}

void EpochOrder::restore(const std::map<std::string, std::string>& state, const std::string& path) {
  auto number = [&](const std::string& key) {
    auto it = state.find(key);
    if (it == state.end()) fail("checkpoint '{}' has no '{}' (data order state)", path, key);
    uint64_t value = 0;
    const std::string& text = it->second;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size())
      fail("checkpoint '{}': '{}' is '{}', not a non-negative integer", path, key, text);
    return value;
  };
  const uint64_t rng_state = number(stream_ + ".rng"), epochs = number(stream_ + ".epoch"),
                 cursor = number(stream_ + ".cursor");
  if (epochs == 0) return;  // saved before the first sample was drawn
  if (cursor > order_.size())
    fail("checkpoint '{}': data cursor {} beyond the {} samples", path, cursor, order_.size());
  rng_.set_state(rng_state);
  start_epoch();  // redraws the saved epoch's order, leaving the RNG where it was
  epochs_ = epochs;
  cursor_ = size_t(cursor);
}

void EpochOrder::start_epoch() {
  epoch_rng_state_ = rng_.state();
  std::iota(order_.begin(), order_.end(), 0);
  for (size_t i = order_.size(); i-- > 1;) std::swap(order_[i], order_[rng_.below(i + 1)]);
  cursor_ = 0;
  ++epochs_;
}

}  // namespace vkp
