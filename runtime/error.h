#pragma once
#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace vkp {

// Every failure in vkpose is an Error whose message names the op, tensor, file or device involved.
struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

template <typename... Args>
[[noreturn]] void fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace vkp
