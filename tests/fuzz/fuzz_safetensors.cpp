// A safetensors file: the header is validated, then every tensor converted to floats.
#include "fuzz_input.h"
#include "trainers/io/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = vkp::fuzz::input_file(data, size, "weights.safetensors");
  vkp::fuzz::expect_read_or_error([&] {
    const vkp::SafeTensorsFile file = vkp::SafeTensorsFile::read(path);
    for (const auto& [name, tensor] : file.tensors) (void)tensor.to_f32();
  });
  return 0;
}
