#pragma once
// The readers take paths: each fuzz input is written to one file per process (in TMPDIR) and read back from it.
// An Error is the expected answer to a malformed file; a crash, a sanitizer report, a hang or any other exception
// is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "runtime/error.h"

namespace vkp::fuzz {

inline std::string input_file(const uint8_t* data, size_t size, const char* name) {
  const char* dir = std::getenv("TMPDIR");
  const std::string path =
      std::string(dir && *dir ? dir : "/tmp") + "/vkpose_fuzz_" + std::to_string(::getpid()) + "_" + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

template <typename Read>
void expect_read_or_error(Read read) {
  try {
    read();
  } catch (const Error&) {
  }
}

}  // namespace vkp::fuzz
