#pragma once
// The Vulkan device: instance, physical-device choice, the profile that picks kernel variants, submission.
#include <vulkan/vulkan.h>

#include <array>
#include <atomic>
#include <memory>
#include <string>
#include <vector>

namespace vkp {

class Kernels;

// Which family of kernel variants to use. CPU drivers (lavapipe) want register tiles and no shared memory;
// GPUs want shared-memory tiles and subgroup reductions. VKPOSE_KERNEL_PROFILE=cpu|gpu overrides the choice.
enum class KernelProfile { Cpu, Gpu };
const char* to_string(KernelProfile profile);

struct DeviceProfile {
  uint32_t index = 0;
  std::string name;
  uint32_t vendor_id = 0;
  uint32_t device_id = 0;
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  std::string driver;
  uint32_t api_version = 0;
  uint32_t subgroup_size = 0;
  bool subgroup_arithmetic = false;
  uint32_t max_shared_memory = 0;
  uint32_t max_workgroup_invocations = 0;
  uint64_t max_storage_buffer_range = 0;
  uint64_t min_storage_buffer_offset_alignment = 0;
  uint64_t min_texel_buffer_offset_alignment = 0;
  uint64_t max_texel_buffer_elements = 0;
  // R32F and RGBA32F uniform texel buffers (format features every Vulkan device must have; checked all the same):
  // kernels may read operands through them (Binding::texel_floats).
  bool texel_operands = false;
  uint64_t max_allocation_size = 0;
  std::vector<uint64_t> heap_sizes;
  // What vkpose lets itself allocate: the largest device-local heap, capped by VK_EXT_memory_budget's budget for
  // it, by the host's available memory on a CPU or integrated device (Mesa 25's lavapipe reports the whole host
  // memory as its heap), and by VKPOSE_DEVICE_MEMORY_LIMIT (bytes, or with a K, M or G suffix).
  uint64_t memory_limit = 0;
  std::string memory_limit_source;  // which of those set it
  bool host_visible_device_memory = false;
  bool int64 = false;
  bool int64_atomics = false;
  bool float32_atomic_add = false;
  bool float16 = false;
  bool push_descriptors = false;
  bool pipeline_robustness = false;  // VK_EXT_pipeline_robustness: per-pipeline bounds-check behaviour
  bool timestamps = false;
  float timestamp_period_ns = 1.0f;
  std::array<uint8_t, VK_UUID_SIZE> pipeline_cache_uuid{};
  KernelProfile kernel_profile = KernelProfile::Gpu;

  std::string type_name() const;
  std::string vendor_name() const;
  std::string describe() const;  // multi-line, for `vkpose devices`
};

struct DeviceOptions {
  std::string selector;       // index or name substring; empty: VKPOSE_DEVICE, else discrete > integrated > CPU
  bool validation = false;    // also on when VKPOSE_VALIDATION=1
  bool use_cache_file = true;  // pipeline cache on disk (XDG cache dir)
};

class Device {
 public:
  // Opens the selected device. Throws an Error listing the available devices when the selector matches none.
  static std::shared_ptr<Device> open(DeviceOptions options = {});
  // Profiles of every physical device, for `vkpose devices`; `selected` receives the index open() would pick.
  static std::vector<DeviceProfile> list(const std::string& selector, uint32_t* selected);
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  const DeviceProfile& profile() const { return profile_; }
  VkDevice handle() const { return device_; }
  VkPhysicalDevice physical() const { return physical_; }
  VkQueue queue() const { return queue_; }
  Kernels& kernels() { return *kernels_; }
  bool validation_enabled() const { return validation_; }
  bool use_push_descriptors() const { return use_push_descriptors_; }
  // Whether pipelines of kernels that keep their own indices in bounds are created with the driver's buffer
  // bounds checks off (VK_EXT_pipeline_robustness; VKPOSE_ROBUSTNESS=driver keeps the driver's default).
  bool unchecked_pipelines() const { return unchecked_pipelines_; }
  // When true, host transfers go through staging copies even if device memory is host-visible
  // (VKPOSE_FORCE_STAGING=1), so the staging path is exercised on lavapipe too.
  bool force_staging() const { return force_staging_; }
  PFN_vkCmdPushDescriptorSetKHR push_descriptor_fn() const { return push_descriptor_fn_; }

  uint32_t memory_type(bool want_host_visible) const;

  // Device memory in use by vkpose's buffers and the limit on it (DeviceProfile::memory_limit until changed);
  // a buffer past the limit is refused with an error naming it, before the driver is asked.
  uint64_t memory_in_use() const { return memory_in_use_; }
  uint64_t memory_limit() const { return memory_limit_; }
  void set_memory_limit(uint64_t bytes, std::string source) {
    memory_limit_ = bytes;
    memory_limit_source_ = std::move(source);
  }
  // Reserves `bytes` for the buffer `name`, or throws an Error naming it and the limit.
  void reserve_memory(uint64_t bytes, const std::string& name);
  void release_memory(uint64_t bytes) { memory_in_use_ -= bytes; }

  // One-shot command buffer: record with `fn`, submit, block on a fence (never spin: lavapipe's workers
  // need the cores).
  template <typename Fn>
  void run_once(Fn&& fn) {
    VkCommandBuffer cmd = begin_once();
    fn(cmd);
    end_once(cmd);
  }
  VkCommandBuffer allocate_command_buffer();
  void free_command_buffer(VkCommandBuffer cmd);
  void submit_and_wait(VkCommandBuffer cmd, const char* what);
  // Submits without waiting; `fence` (unsignaled) is signaled when the command buffer has run.
  void submit(VkCommandBuffer cmd, VkFence fence, const char* what);
  // Waits up to `timeout_ns` for `fence`: true when signaled, false on timeout.
  bool wait(VkFence fence, uint64_t timeout_ns, const char* what);
  VkFence create_fence();

  // Validation messages of severity error since start; tests fail when this grows.
  static std::atomic<int>& validation_error_count();

 private:
  Device() = default;
  VkCommandBuffer begin_once();
  void end_once(VkCommandBuffer cmd);

  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  VkPhysicalDeviceMemoryProperties memory_properties_{};
  DeviceProfile profile_;
  bool validation_ = false;
  bool use_push_descriptors_ = false;
  bool unchecked_pipelines_ = false;
  bool force_staging_ = false;
  PFN_vkCmdPushDescriptorSetKHR push_descriptor_fn_ = nullptr;
  std::unique_ptr<Kernels> kernels_;
  std::atomic<uint64_t> memory_in_use_{0};
  std::atomic<uint64_t> memory_limit_{0};
  std::string memory_limit_source_;
};

// Throws an Error naming `what` and the VkResult when `result` is not VK_SUCCESS.
void check_vk(VkResult result, const char* what);
const char* vk_result_name(VkResult result);

}  // namespace vkp
