#pragma once
#include <cstddef>
#include <cstdint>

namespace vkp {
// One compiled shader, generated into the build by cmake/shaders.cmake.
struct EmbeddedKernel {
  const char* name;  // "<family>/<file>" without extension
  const uint32_t* words;
  size_t word_count;
};
extern const EmbeddedKernel kEmbeddedKernels[];
extern const size_t kEmbeddedKernelCount;
}  // namespace vkp
