// The Event Camera Dataset's text files: events.txt, groundtruth.txt, images.txt and calib.txt from the same bytes.
#include "data/event_camera.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace ec = vkp::event_camera;
  const std::string path = vkp::fuzz::input_file(data, size, "events.txt");
  vkp::fuzz::expect_read_or_error([&] { ec::for_each_event(path, [](const ec::Event&) {}); });
  vkp::fuzz::expect_read_or_error([&] { ec::read_groundtruth(path); });
  vkp::fuzz::expect_read_or_error([&] { ec::read_images(path); });
  vkp::fuzz::expect_read_or_error([&] { ec::read_calib(path); });
  return 0;
}
