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

// The premise of test_main.cpp's listener and of vkpose's exit status 3: an error the validation layer reports
// reaches Device::validation_error_count(). vkResetFences with no fence breaks
// VUID-vkResetFences-fenceCount-arraylength, which the layer's parameter checks catch (it prints one
// "[vkpose validation error]"); the count is put back, so the listener does not fail this test for it.
TEST(Device, ValidationLayerErrorsAreCounted) {
  VkDevice dev = test::device()->handle();
  VkFenceCreateInfo info{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  VkFence fence = VK_NULL_HANDLE;
  ASSERT_EQ(vkCreateFence(dev, &info, nullptr, &fence), VK_SUCCESS);
  int before = Device::validation_error_count().load();
  vkResetFences(dev, 0, &fence);
  int reported = Device::validation_error_count().load() - before;
  Device::validation_error_count() -= reported;
  vkDestroyFence(dev, fence, nullptr);
  EXPECT_GE(reported, 1);
}

TEST(Kernels, RegistryHoldsEmbeddedShaders) {
  auto names = Kernels::names();
  EXPECT_NE(std::find(names.begin(), names.end(), "runtime/fill"), names.end());
  EXPECT_FALSE(Kernels::exists("no/such_kernel"));
}

// prepare() compiles a graph's pipelines on several threads: each distinct key once, the same handles as a later
// lookup returns, and a kernel missing from the registry is an error naming it.
TEST(Kernels, PrepareCompilesEachDistinctPipelineOnceInParallel) {
  Kernels& k = test::device()->kernels();
  // Specializations no other test uses (a fill value seen nowhere else), so all are new to this registry.
  std::vector<PipelineKey> keys;
  for (uint32_t v : {7001u, 7002u, 7003u, 7004u}) keys.push_back({"runtime/fill", {v}, 1});
  keys.push_back(keys[0]);
  size_t before = k.pipelines_created();
  k.prepare(keys, 3);
  EXPECT_EQ(k.pipelines_created(), before + 4);
  EXPECT_EQ(k.pipeline("runtime/fill", {7002u}, 1).pipeline, k.pipeline("runtime/fill", {7002u}, 1).pipeline);
  EXPECT_EQ(k.pipelines_created(), before + 4);
  try {
    k.prepare({{"no/such_kernel", {}, 1}, {"runtime/fill", {7005u}, 1}}, 2);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no/such_kernel"), std::string::npos) << e.what();
  }
  EXPECT_GE(k.compile_stats().pipelines, 5u);
}

}  // namespace
}  // namespace vkp
