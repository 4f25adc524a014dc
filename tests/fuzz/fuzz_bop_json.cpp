// BOP's JSON files: scene_gt.json, scene_camera.json, scene_gt_info.json and models_info.json from the same bytes.
#include "data/bop.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = vkp::fuzz::input_file(data, size, "scene.json");
  vkp::fuzz::expect_read_or_error([&] { vkp::bop::read_scene_gt(path); });
  vkp::fuzz::expect_read_or_error([&] { vkp::bop::read_scene_camera(path); });
  vkp::fuzz::expect_read_or_error([&] { vkp::bop::read_scene_gt_info(path); });
  vkp::fuzz::expect_read_or_error([&] { vkp::bop::read_models_info(path); });
  return 0;
}
