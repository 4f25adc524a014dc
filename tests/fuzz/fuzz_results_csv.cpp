// A BOP results CSV (scene_id,im_id,obj_id,score,R,t,time).
#include "data/bop.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = vkp::fuzz::input_file(data, size, "results.csv");
  vkp::fuzz::expect_read_or_error([&] { vkp::bop::read_results_csv(path); });
  return 0;
}
