#pragma once
// Deterministic random numbers for initialization and data: the same (seed, stream name) gives the same
// sequence on every platform (no std:: distributions, whose output differs between standard libraries).
#include <cmath>
#include <cstdint>
#include <string>

namespace vkp {

inline uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

class Rng {
 public:
  explicit Rng(uint64_t seed, const std::string& stream = "") {
    uint64_t h = 1469598103934665603ull;  // FNV-1a of the stream name
    for (char c : stream) h = (h ^ uint8_t(c)) * 1099511628211ull;
    state_ = seed ^ h;
  }
  uint64_t next() { return splitmix64(state_); }
  double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  double normal() {  // Box-Muller
    double u1 = uniform(), u2 = uniform();
    if (u1 < 1e-300) u1 = 1e-300;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  uint64_t below(uint64_t n) { return next() % n; }

  // The whole generator state, for checkpoints: set_state(state()) continues the same sequence.
  uint64_t state() const { return state_; }
  void set_state(uint64_t state) { state_ = state; }

 private:
  uint64_t state_;
};

}  // namespace vkp
