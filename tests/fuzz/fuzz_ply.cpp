// PLY files: the vertex reader of the metrics (data/ply.h).
#include "data/ply.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = vkp::fuzz::input_file(data, size, "model.ply");
  vkp::fuzz::expect_read_or_error([&] { vkp::data::read_ply_vertices(path); });
  return 0;
}
