#include <gtest/gtest.h>

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/kernels.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

TEST(Device, ProfileIsRecorded) {
  const DeviceProfile& p = test::device()->profile();
  EXPECT_FALSE(p.name.empty());
  EXPECT_GT(p.subgroup_size, 0u);
  EXPECT_GT(p.max_storage_buffer_range, 0u);
  EXPECT_FALSE(p.heap_sizes.empty());
  EXPECT_TRUE(test::device()->validation_enabled());
}

TEST(Device, UnknownSelectorListsAvailableDevices) {
  try {
    Device::open({.selector = "no-such-gpu-xyz"});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("no-such-gpu-xyz"), std::string::npos) << msg;
    EXPECT_NE(msg.find(test::device()->profile().name), std::string::npos) << msg;
  }
  EXPECT_THROW(Device::open({.selector = "97"}), Error);
}

TEST(Kernels, RegistryHoldsEmbeddedShaders) {
  auto names = Kernels::names();
  EXPECT_NE(std::find(names.begin(), names.end(), "runtime/fill"), names.end());
  EXPECT_FALSE(Kernels::exists("no/such_kernel"));
}

}  // namespace
}  // namespace vkp
