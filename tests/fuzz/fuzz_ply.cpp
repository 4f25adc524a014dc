// PLY files: the strict checker load_mesh runs before assimp (render/ply_check.h) and the vertex reader of the
// metrics (data/ply.h).
#include "data/ply.h"
#include "fuzz_input.h"
#include "render/ply_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  vkp::fuzz::expect_read_or_error(
      [&] { vkp::check_ply("model.ply", std::string_view(reinterpret_cast<const char*>(data), size)); });
  const std::string path = vkp::fuzz::input_file(data, size, "model.ply");
  vkp::fuzz::expect_read_or_error([&] { vkp::data::read_ply_vertices(path); });
  return 0;
}
