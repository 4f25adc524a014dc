#pragma once
// Wall time for progress lines and reports.
#include <chrono>

namespace vkp {

// Seconds of wall time since `start`.
inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace vkp
