// Test entry point: every test fails when the validation layer reported an error during it.
#include <gtest/gtest.h>

#include "runtime/device.h"

namespace {

class ValidationListener : public testing::EmptyTestEventListener {
  void OnTestStart(const testing::TestInfo&) override { before_ = vkp::Device::validation_error_count().load(); }
  void OnTestEnd(const testing::TestInfo& info) override {
    int errors = vkp::Device::validation_error_count().load() - before_;
    if (errors > 0) ADD_FAILURE() << errors << " Vulkan validation error(s) during " << info.name();
  }
  int before_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  testing::UnitTest::GetInstance()->listeners().Append(new ValidationListener);
  return RUN_ALL_TESTS();
}
