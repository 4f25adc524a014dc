#include "runtime/device.h"

#include <algorithm>
#include <cstdlib>
#include <cctype>
#include <cstring>
#include <fstream>
#include <iostream>

#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/kernels.h"

namespace vkp {

const char* vk_result_name(VkResult result) {
  switch (result) {
    case VK_SUCCESS: return "VK_SUCCESS";
    case VK_NOT_READY: return "VK_NOT_READY";
    case VK_TIMEOUT: return "VK_TIMEOUT";
    case VK_INCOMPLETE: return "VK_INCOMPLETE";
    case VK_ERROR_OUT_OF_HOST_MEMORY: return "VK_ERROR_OUT_OF_HOST_MEMORY (out of host memory)";
    case VK_ERROR_OUT_OF_DEVICE_MEMORY: return "VK_ERROR_OUT_OF_DEVICE_MEMORY (out of device memory)";
    case VK_ERROR_INITIALIZATION_FAILED: return "VK_ERROR_INITIALIZATION_FAILED";
    case VK_ERROR_DEVICE_LOST: return "VK_ERROR_DEVICE_LOST (the device was lost; a kernel may have faulted)";
    case VK_ERROR_MEMORY_MAP_FAILED: return "VK_ERROR_MEMORY_MAP_FAILED";
    case VK_ERROR_LAYER_NOT_PRESENT: return "VK_ERROR_LAYER_NOT_PRESENT";
    case VK_ERROR_EXTENSION_NOT_PRESENT: return "VK_ERROR_EXTENSION_NOT_PRESENT";
    case VK_ERROR_FEATURE_NOT_PRESENT: return "VK_ERROR_FEATURE_NOT_PRESENT";
    case VK_ERROR_INCOMPATIBLE_DRIVER: return "VK_ERROR_INCOMPATIBLE_DRIVER (no Vulkan driver found)";
    case VK_ERROR_TOO_MANY_OBJECTS: return "VK_ERROR_TOO_MANY_OBJECTS";
    case VK_ERROR_OUT_OF_POOL_MEMORY: return "VK_ERROR_OUT_OF_POOL_MEMORY";
    default: return "VkResult error";
  }
}

void check_vk(VkResult result, const char* what) {
  if (result != VK_SUCCESS) fail("Vulkan: {} failed: {} ({})", what, vk_result_name(result), int(result));
}

const char* to_string(KernelProfile profile) { return profile == KernelProfile::Cpu ? "cpu" : "gpu"; }

std::string DeviceProfile::type_name() const {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return "CPU";
    default: return "other";
  }
}

std::string DeviceProfile::vendor_name() const {
  switch (vendor_id) {
    case 0x10de: return "NVIDIA";
    case 0x1002: return "AMD";
    case 0x8086: return "Intel";
    case 0x106b: return "Apple";
    case 0x13b5: return "ARM";
    case 0x5143: return "Qualcomm";
    case 0x10005: return "Mesa";
    default: return fmt::format("0x{:x}", vendor_id);
  }
}

std::string DeviceProfile::describe() const {
  auto yes = [](bool b) { return b ? "yes" : "no"; };
  std::string heaps;
  for (uint64_t h : heap_sizes) heaps += fmt::format("{}{:.1f} GiB", heaps.empty() ? "" : ", ", h / 1073741824.0);
  return fmt::format(
      "  name:                 {}\n"
      "  vendor / type:        {} / {}\n"
      "  driver / api:         {} / {}.{}.{}\n"
      "  subgroup size:        {} (arithmetic ops: {})\n"
      "  shared memory:        {} KiB, {} invocations per workgroup\n"
      "  max storage buffer:   {} MiB (offset alignment {} B), max allocation {} MiB\n"
      "  heaps:                {} (host-visible device memory: {})\n"
      "  memory limit:         {:.1f} GiB ({})\n"
      "  int64 / atomics:      {} / int64 {} , float32 add {}\n"
      "  fp16:                 {}\n"
      "  push descriptors:     {}\n"
      "  texel buffers:        {} (R32F, RGBA32F; up to {}M texels, offset alignment {} B)\n"
      "  timestamps:           {} ({} ns per tick)\n"
      "  kernel profile:       {}\n",
      name, vendor_name(), type_name(), driver, VK_API_VERSION_MAJOR(api_version), VK_API_VERSION_MINOR(api_version),
      VK_API_VERSION_PATCH(api_version), subgroup_size, yes(subgroup_arithmetic), max_shared_memory / 1024,
      max_workgroup_invocations, max_storage_buffer_range >> 20, min_storage_buffer_offset_alignment,
      max_allocation_size >> 20, heaps, yes(host_visible_device_memory), memory_limit / 1073741824.0,
      memory_limit_source, yes(int64), yes(int64_atomics),
      yes(float32_atomic_add), yes(float16), yes(push_descriptors), yes(texel_operands),
      max_texel_buffer_elements >> 20, min_texel_buffer_offset_alignment, yes(timestamps), timestamp_period_ns,
      to_string(kernel_profile));
}

std::atomic<int>& Device::validation_error_count() {
  static std::atomic<int> count{0};
  return count;
}

namespace {

bool env_flag(const char* name) {
  const char* v = std::getenv(name);
  return v && *v && std::strcmp(v, "0") != 0;
}

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                     VkDebugUtilsMessageTypeFlagsEXT,
                                                     const VkDebugUtilsMessengerCallbackDataEXT* data, void*) {
  if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) {
    Device::validation_error_count()++;
    std::cerr << "[vkpose validation error] " << data->pMessage << "\n";
  } else if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    std::cerr << "[vkpose validation warning] " << data->pMessage << "\n";
  }
  return VK_FALSE;
}

bool has_extension(const std::vector<VkExtensionProperties>& list, const char* name) {
  return std::any_of(list.begin(), list.end(), [&](const auto& e) { return std::strcmp(e.extensionName, name) == 0; });
}

struct InstanceHandle {
  VkInstance instance = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
  bool validation = false;
};

InstanceHandle create_instance(bool validation) {
  uint32_t count = 0;
  vkEnumerateInstanceExtensionProperties(nullptr, &count, nullptr);
  std::vector<VkExtensionProperties> extensions(count);
  vkEnumerateInstanceExtensionProperties(nullptr, &count, extensions.data());

  std::vector<const char*> enabled;
  VkInstanceCreateFlags flags = 0;
  if (has_extension(extensions, VK_KHR_PORTABILITY_ENUMERATION_EXTENSION_NAME)) {
    enabled.push_back(VK_KHR_PORTABILITY_ENUMERATION_EXTENSION_NAME);  // MoltenVK
    flags |= VK_INSTANCE_CREATE_ENUMERATE_PORTABILITY_BIT_KHR;
  }
  std::vector<const char*> layers;
  if (validation) {
    vkEnumerateInstanceLayerProperties(&count, nullptr);
    std::vector<VkLayerProperties> available(count);
    vkEnumerateInstanceLayerProperties(&count, available.data());
    const char* layer = "VK_LAYER_KHRONOS_validation";
    bool found = std::any_of(available.begin(), available.end(),
                             [&](const auto& l) { return std::strcmp(l.layerName, layer) == 0; });
    if (!found) fail("validation requested but {} is not installed (Debian: vulkan-validationlayers)", layer);
    layers.push_back(layer);
    enabled.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }

  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "vkpose";
  app.apiVersion = VK_API_VERSION_1_2;
  VkInstanceCreateInfo info{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  info.flags = flags;
  info.pApplicationInfo = &app;
  info.enabledLayerCount = uint32_t(layers.size());
  info.ppEnabledLayerNames = layers.data();
  info.enabledExtensionCount = uint32_t(enabled.size());
  info.ppEnabledExtensionNames = enabled.data();

  // Synchronization validation checks the recorder's barriers against every hazard the layer can see.
  VkValidationFeatureEnableEXT sync = VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT;
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  features.enabledValidationFeatureCount = 1;
  features.pEnabledValidationFeatures = &sync;
  if (validation) info.pNext = &features;

  InstanceHandle handle;
  VkResult result = vkCreateInstance(&info, nullptr, &handle.instance);
  if (result == VK_ERROR_INCOMPATIBLE_DRIVER)
    fail("no Vulkan driver found; on Debian install mesa-vulkan-drivers (lavapipe) or a GPU driver");
  check_vk(result, "vkCreateInstance");
  handle.validation = validation;
  if (validation) {
    VkDebugUtilsMessengerCreateInfoEXT messenger{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
    messenger.messageSeverity =
        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT;
    messenger.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                            VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                            VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
    messenger.pfnUserCallback = on_validation_message;
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(handle.instance, "vkCreateDebugUtilsMessengerEXT"));
    check_vk(create(handle.instance, &messenger, nullptr, &handle.messenger), "vkCreateDebugUtilsMessengerEXT");
    // A test hook (cli.validation_error_fails): one message of error severity through the messenger, as the
    // layer sends them, so a test can check that a validation error fails the run without an invalid call.
    if (env_flag("VKPOSE_TEST_INJECT_VALIDATION_ERROR")) {
      auto submit = reinterpret_cast<PFN_vkSubmitDebugUtilsMessageEXT>(
          vkGetInstanceProcAddr(handle.instance, "vkSubmitDebugUtilsMessageEXT"));
      VkDebugUtilsMessengerCallbackDataEXT data{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
      data.pMessageIdName = "vkpose-test-injected";
      data.pMessage = "injected by VKPOSE_TEST_INJECT_VALIDATION_ERROR=1";
      submit(handle.instance, VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
             VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT, &data);
    }
  }
  return handle;
}

void destroy_instance(InstanceHandle& handle) {
  if (handle.messenger) {
    auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(handle.instance, "vkDestroyDebugUtilsMessengerEXT"));
    destroy(handle.instance, handle.messenger, nullptr);
  }
  if (handle.instance) vkDestroyInstance(handle.instance, nullptr);
  handle = {};
}

std::vector<VkPhysicalDevice> physical_devices(VkInstance instance) {
  uint32_t count = 0;
  check_vk(vkEnumeratePhysicalDevices(instance, &count, nullptr), "vkEnumeratePhysicalDevices");
  std::vector<VkPhysicalDevice> devices(count);
  check_vk(vkEnumeratePhysicalDevices(instance, &count, devices.data()), "vkEnumeratePhysicalDevices");
  return devices;
}

// Bytes from "123", "512K", "64M" or "4G" (binary units); fails naming VKPOSE_DEVICE_MEMORY_LIMIT otherwise.
uint64_t parse_bytes(const char* text) {
  char* end = nullptr;
  double value = std::strtod(text, &end);
  uint64_t unit = 1;
  if (end && *end) {
    switch (std::toupper(static_cast<unsigned char>(*end))) {
      case 'K': unit = 1ull << 10; break;
      case 'M': unit = 1ull << 20; break;
      case 'G': unit = 1ull << 30; break;
      default: unit = 0;
    }
    if (unit && end[1] && !(std::toupper(static_cast<unsigned char>(end[1])) == 'B' && !end[2])) unit = 0;
  }
  if (end == text || unit == 0 || !(value > 0) || value * double(unit) > 1.8e19)
    fail("VKPOSE_DEVICE_MEMORY_LIMIT must be a positive size such as 4G, 512M or 1073741824, got '{}'", text);
  return uint64_t(value * double(unit));
}

// The host's MemAvailable from /proc/meminfo, 0 where unreadable.
uint64_t host_available_memory() {
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  uint64_t kib = 0;
  std::string unit;
  while (meminfo >> key >> kib >> unit)
    if (key == "MemAvailable:") return kib * 1024;
  return 0;
}

void set_memory_limit(DeviceProfile& p, VkPhysicalDevice physical, bool has_budget) {
  uint32_t heap_index = 0;
  uint64_t heap = 0;
  VkPhysicalDeviceMemoryBudgetPropertiesEXT budget{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MEMORY_BUDGET_PROPERTIES_EXT};
  VkPhysicalDeviceMemoryProperties2 memory{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MEMORY_PROPERTIES_2};
  if (has_budget) memory.pNext = &budget;
  vkGetPhysicalDeviceMemoryProperties2(physical, &memory);
  const auto& props = memory.memoryProperties;
  for (uint32_t i = 0; i < props.memoryHeapCount; ++i)
    if ((props.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT) && props.memoryHeaps[i].size > heap)
      heap = props.memoryHeaps[i].size, heap_index = i;
  p.memory_limit = heap;
  p.memory_limit_source = "the largest device-local heap";
  auto cap = [&](uint64_t bytes, std::string source) {
    if (bytes > 0 && (p.memory_limit == 0 || bytes < p.memory_limit)) p.memory_limit = bytes, p.memory_limit_source = std::move(source);
  };
  if (has_budget) cap(budget.heapBudget[heap_index], "VK_EXT_memory_budget");
  // A CPU driver's or integrated GPU's "device" memory is the host's: never promise more than the host has free.
  if (p.type == VK_PHYSICAL_DEVICE_TYPE_CPU || p.type == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU)
    cap(host_available_memory(), "the host's available memory");
  if (const char* limit = std::getenv("VKPOSE_DEVICE_MEMORY_LIMIT"); limit && *limit) {
    p.memory_limit = parse_bytes(limit);
    p.memory_limit_source = "VKPOSE_DEVICE_MEMORY_LIMIT";
  }
}

DeviceProfile read_profile(VkPhysicalDevice physical, uint32_t index) {
  DeviceProfile p;
  p.index = index;
  VkPhysicalDeviceSubgroupProperties subgroup{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES};
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  subgroup.pNext = &driver;
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props.pNext = &subgroup;
  vkGetPhysicalDeviceProperties2(physical, &props);
  const auto& limits = props.properties.limits;
  p.name = props.properties.deviceName;
  p.vendor_id = props.properties.vendorID;
  p.device_id = props.properties.deviceID;
  p.type = props.properties.deviceType;
  p.api_version = props.properties.apiVersion;
  p.driver = fmt::format("{} {}", driver.driverName, driver.driverInfo);
  p.subgroup_size = subgroup.subgroupSize;
  p.subgroup_arithmetic = (subgroup.supportedOperations & VK_SUBGROUP_FEATURE_ARITHMETIC_BIT) &&
                          (subgroup.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT);
  p.max_shared_memory = limits.maxComputeSharedMemorySize;
  p.max_workgroup_invocations = limits.maxComputeWorkGroupInvocations;
  p.max_storage_buffer_range = limits.maxStorageBufferRange;
  p.min_storage_buffer_offset_alignment = limits.minStorageBufferOffsetAlignment;
  p.min_texel_buffer_offset_alignment = limits.minTexelBufferOffsetAlignment;
  p.max_texel_buffer_elements = limits.maxTexelBufferElements;
  p.texel_operands = true;
  for (VkFormat format : {VK_FORMAT_R32_SFLOAT, VK_FORMAT_R32G32B32A32_SFLOAT}) {
    VkFormatProperties f;
    vkGetPhysicalDeviceFormatProperties(physical, format, &f);
    p.texel_operands &= (f.bufferFeatures & VK_FORMAT_FEATURE_UNIFORM_TEXEL_BUFFER_BIT) != 0;
  }
  p.timestamps = limits.timestampComputeAndGraphics;
  p.timestamp_period_ns = limits.timestampPeriod;
  std::copy(std::begin(props.properties.pipelineCacheUUID), std::end(props.properties.pipelineCacheUUID),
            p.pipeline_cache_uuid.begin());

  VkPhysicalDeviceMaintenance3Properties maint3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  VkPhysicalDeviceProperties2 props2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props2.pNext = &maint3;
  vkGetPhysicalDeviceProperties2(physical, &props2);
  p.max_allocation_size = maint3.maxMemoryAllocationSize;

  VkPhysicalDeviceMemoryProperties memory;
  vkGetPhysicalDeviceMemoryProperties(physical, &memory);
  for (uint32_t i = 0; i < memory.memoryHeapCount; ++i)
    if (memory.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT) p.heap_sizes.push_back(memory.memoryHeaps[i].size);
  for (uint32_t i = 0; i < memory.memoryTypeCount; ++i) {
    auto f = memory.memoryTypes[i].propertyFlags;
    if ((f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT) && (f & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) &&
        (f & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT))
      p.host_visible_device_memory = true;
  }

  VkPhysicalDeviceShaderAtomicInt64Features atomic64{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_ATOMIC_INT64_FEATURES};
  VkPhysicalDeviceShaderAtomicFloatFeaturesEXT atomic_float{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_ATOMIC_FLOAT_FEATURES_EXT};
  VkPhysicalDeviceShaderFloat16Int8Features f16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_FLOAT16_INT8_FEATURES};
  atomic64.pNext = &f16;
  uint32_t ext_count = 0;
  vkEnumerateDeviceExtensionProperties(physical, nullptr, &ext_count, nullptr);
  std::vector<VkExtensionProperties> extensions(ext_count);
  vkEnumerateDeviceExtensionProperties(physical, nullptr, &ext_count, extensions.data());
  bool has_float_atomics = has_extension(extensions, VK_EXT_SHADER_ATOMIC_FLOAT_EXTENSION_NAME);
  if (has_float_atomics) f16.pNext = &atomic_float;
  VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features.pNext = &atomic64;
  vkGetPhysicalDeviceFeatures2(physical, &features);
  p.int64 = features.features.shaderInt64;
  p.int64_atomics = atomic64.shaderBufferInt64Atomics;
  p.float32_atomic_add = has_float_atomics && atomic_float.shaderBufferFloat32AtomicAdd;
  p.float16 = f16.shaderFloat16;
  p.push_descriptors = has_extension(extensions, VK_KHR_PUSH_DESCRIPTOR_EXTENSION_NAME);
  if (has_extension(extensions, VK_EXT_PIPELINE_ROBUSTNESS_EXTENSION_NAME)) {
    VkPhysicalDevicePipelineRobustnessFeaturesEXT robustness{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PIPELINE_ROBUSTNESS_FEATURES_EXT};
    VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
    f2.pNext = &robustness;
    vkGetPhysicalDeviceFeatures2(physical, &f2);
    p.pipeline_robustness = robustness.pipelineRobustness;
  }
  set_memory_limit(p, physical, has_extension(extensions, VK_EXT_MEMORY_BUDGET_EXTENSION_NAME));

  p.kernel_profile = p.type == VK_PHYSICAL_DEVICE_TYPE_CPU ? KernelProfile::Cpu : KernelProfile::Gpu;
  if (const char* forced = std::getenv("VKPOSE_KERNEL_PROFILE"); forced && *forced) {
    if (std::strcmp(forced, "cpu") == 0) p.kernel_profile = KernelProfile::Cpu;
    else if (std::strcmp(forced, "gpu") == 0) p.kernel_profile = KernelProfile::Gpu;
    else fail("VKPOSE_KERNEL_PROFILE must be 'cpu' or 'gpu', got '{}'", forced);
  }
  return p;
}

int type_rank(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return 3;
    default: return 4;
  }
}

uint32_t select_device(const std::vector<DeviceProfile>& profiles, std::string selector) {
  if (profiles.empty()) fail("no Vulkan devices found; on Debian install mesa-vulkan-drivers for lavapipe");
  if (selector.empty())
    if (const char* env = std::getenv("VKPOSE_DEVICE")) selector = env;
  if (selector.empty()) {
    // Discrete > integrated > virtual > CPU; between two of one kind, the first the loader lists (a newer driver
    // is not always the faster one: Mesa 25's lavapipe runs GEMMs no faster than 22.3's; docs/throughput.md).
    uint32_t best = 0;
    for (uint32_t i = 1; i < profiles.size(); ++i)
      if (type_rank(profiles[i].type) < type_rank(profiles[best].type)) best = i;
    // In a data-parallel job the ranks of one node take the devices of that kind in turn: node-local rank l
    // gets the l-th (modulo their count).
    std::vector<uint32_t> same_kind;
    for (uint32_t i = 0; i < profiles.size(); ++i)
      if (type_rank(profiles[i].type) == type_rank(profiles[best].type)) same_kind.push_back(i);
    return same_kind[size_t(World::get().local_rank()) % same_kind.size()];
  }
  bool numeric = std::all_of(selector.begin(), selector.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (numeric) {
    unsigned long index = std::stoul(selector);
    if (index < profiles.size()) return uint32_t(index);
  } else {
    auto lower = [](std::string s) {
      std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
      return s;
    };
    for (uint32_t i = 0; i < profiles.size(); ++i)
      if (lower(profiles[i].name + " " + profiles[i].driver).find(lower(selector)) != std::string::npos) return i;
  }
  std::string available;
  for (const auto& p : profiles)
    available += fmt::format("\n  [{}] {} ({}, {})", p.index, p.name, p.type_name(), p.driver);
  fail("no Vulkan device matches '{}' (VKPOSE_DEVICE takes an index or a substring of the name or driver, such as "
       "'Mesa 25'); available:{}",
       selector, available);
}

}  // namespace

std::vector<DeviceProfile> Device::list(const std::string& selector, uint32_t* selected) {
  InstanceHandle instance = create_instance(false);
  std::vector<DeviceProfile> profiles;
  try {
    auto devices = physical_devices(instance.instance);
    for (uint32_t i = 0; i < devices.size(); ++i) profiles.push_back(read_profile(devices[i], i));
    if (selected) *selected = select_device(profiles, selector);
  } catch (...) {
    destroy_instance(instance);
    throw;
  }
  destroy_instance(instance);
  return profiles;
}

std::shared_ptr<Device> Device::open(DeviceOptions options) {
  std::shared_ptr<Device> dev(new Device());
  bool validation = options.validation || env_flag("VKPOSE_VALIDATION");
  InstanceHandle instance = create_instance(validation);
  dev->instance_ = instance.instance;
  dev->messenger_ = instance.messenger;
  dev->validation_ = validation;

  auto devices = physical_devices(dev->instance_);
  std::vector<DeviceProfile> profiles;
  for (uint32_t i = 0; i < devices.size(); ++i) profiles.push_back(read_profile(devices[i], i));
  uint32_t index = select_device(profiles, options.selector);
  dev->physical_ = devices[index];
  dev->profile_ = profiles[index];
  vkGetPhysicalDeviceMemoryProperties(dev->physical_, &dev->memory_properties_);

  uint32_t family_count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(dev->physical_, &family_count, nullptr);
  std::vector<VkQueueFamilyProperties> families(family_count);
  vkGetPhysicalDeviceQueueFamilyProperties(dev->physical_, &family_count, families.data());
  bool found = false;
  for (uint32_t i = 0; i < family_count && !found; ++i)
    if (families[i].queueFlags & VK_QUEUE_COMPUTE_BIT) dev->queue_family_ = i, found = true;
  if (!found) fail("device '{}' has no compute queue", dev->profile_.name);
  if (families[dev->queue_family_].timestampValidBits == 0) dev->profile_.timestamps = false;

  const DeviceProfile& p = dev->profile_;
  std::vector<const char*> extensions;
  dev->use_push_descriptors_ = p.push_descriptors && !env_flag("VKPOSE_NO_PUSH_DESCRIPTORS");
  if (dev->use_push_descriptors_) extensions.push_back(VK_KHR_PUSH_DESCRIPTOR_EXTENSION_NAME);
  if (p.float32_atomic_add) extensions.push_back(VK_EXT_SHADER_ATOMIC_FLOAT_EXTENSION_NAME);
  const char* robustness_env = std::getenv("VKPOSE_ROBUSTNESS");
  std::string robustness_mode = robustness_env && *robustness_env ? robustness_env : "unchecked";
  if (robustness_mode != "unchecked" && robustness_mode != "driver")
    fail("VKPOSE_ROBUSTNESS must be 'unchecked' or 'driver', got '{}'", robustness_mode);
  dev->unchecked_pipelines_ = p.pipeline_robustness && robustness_mode == "unchecked";
  if (dev->unchecked_pipelines_) extensions.push_back(VK_EXT_PIPELINE_ROBUSTNESS_EXTENSION_NAME);
  dev->force_staging_ = env_flag("VKPOSE_FORCE_STAGING") || !p.host_visible_device_memory;

  VkPhysicalDeviceShaderAtomicFloatFeaturesEXT atomic_float{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_ATOMIC_FLOAT_FEATURES_EXT};
  atomic_float.shaderBufferFloat32AtomicAdd = p.float32_atomic_add;
  VkPhysicalDeviceVulkan12Features v12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  v12.shaderBufferInt64Atomics = p.int64_atomics;
  v12.shaderFloat16 = p.float16;
  v12.storageBuffer8BitAccess = VK_FALSE;
  if (p.float32_atomic_add) v12.pNext = &atomic_float;
  VkPhysicalDevicePipelineRobustnessFeaturesEXT robustness{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PIPELINE_ROBUSTNESS_FEATURES_EXT};
  robustness.pipelineRobustness = VK_TRUE;
  if (dev->unchecked_pipelines_) {
    robustness.pNext = v12.pNext;
    v12.pNext = &robustness;
  }
  VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features.features.shaderInt64 = p.int64;
  features.pNext = &v12;

  float priority = 1.0f;
  VkDeviceQueueCreateInfo queue{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  queue.queueFamilyIndex = dev->queue_family_;
  queue.queueCount = 1;
  queue.pQueuePriorities = &priority;
  VkDeviceCreateInfo info{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  info.pNext = &features;
  info.queueCreateInfoCount = 1;
  info.pQueueCreateInfos = &queue;
  info.enabledExtensionCount = uint32_t(extensions.size());
  info.ppEnabledExtensionNames = extensions.data();
  check_vk(vkCreateDevice(dev->physical_, &info, nullptr, &dev->device_), "vkCreateDevice");
  vkGetDeviceQueue(dev->device_, dev->queue_family_, 0, &dev->queue_);
  if (dev->use_push_descriptors_)
    dev->push_descriptor_fn_ = reinterpret_cast<PFN_vkCmdPushDescriptorSetKHR>(
        vkGetDeviceProcAddr(dev->device_, "vkCmdPushDescriptorSetKHR"));

  VkCommandPoolCreateInfo pool{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pool.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pool.queueFamilyIndex = dev->queue_family_;
  check_vk(vkCreateCommandPool(dev->device_, &pool, nullptr, &dev->pool_), "vkCreateCommandPool");
  VkFenceCreateInfo fence{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  check_vk(vkCreateFence(dev->device_, &fence, nullptr, &dev->fence_), "vkCreateFence");
  dev->set_memory_limit(dev->profile_.memory_limit, dev->profile_.memory_limit_source);
  dev->kernels_ = std::make_unique<Kernels>(*dev, options.use_cache_file);
  return dev;
}

Device::~Device() {
  if (device_) vkDeviceWaitIdle(device_);
  kernels_.reset();
  if (fence_) vkDestroyFence(device_, fence_, nullptr);
  if (pool_) vkDestroyCommandPool(device_, pool_, nullptr);
  if (device_) vkDestroyDevice(device_, nullptr);
  InstanceHandle instance{instance_, messenger_, validation_};
  destroy_instance(instance);
}

void Device::reserve_memory(uint64_t bytes, const std::string& name) {
  uint64_t limit = memory_limit_;
  uint64_t before = memory_in_use_.fetch_add(bytes);
  if (limit && before + bytes > limit) {
    memory_in_use_ -= bytes;
    std::string heap = profile_.heap_sizes.empty()
                           ? std::string()
                           : fmt::format("; its largest heap is {:.1f} GiB",
                                         *std::max_element(profile_.heap_sizes.begin(), profile_.heap_sizes.end()) /
                                             1073741824.0);
    fail("out of device memory: '{}' needs {:.1f} MiB but {:.1f} MiB of the {:.1f} MiB limit on '{}' are in use "
         "(the limit is {}{}; VKPOSE_DEVICE_MEMORY_LIMIT sets it)",
         name, bytes / 1048576.0, before / 1048576.0, limit / 1048576.0, profile_.name, memory_limit_source_, heap);
  }
}

uint32_t Device::memory_type(bool want_host_visible) const {
  // Tensors prefer memory that is device-local and host-visible (lavapipe, integrated GPUs, resizable BAR),
  // so uploads are a memcpy; staging buffers need host-visible memory of any kind.
  int best = -1, best_score = -1;
  for (uint32_t i = 0; i < memory_properties_.memoryTypeCount; ++i) {
    auto f = memory_properties_.memoryTypes[i].propertyFlags;
    bool host = (f & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) && (f & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    bool local = f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
    if (want_host_visible && !host) continue;
    int score = want_host_visible ? (local ? 1 : 2) : (local ? 2 : 0) + (host ? 1 : 0);
    if (score > best_score) best = int(i), best_score = score;
  }
  if (best < 0)
    fail("device '{}' has no {} memory type", profile_.name, want_host_visible ? "host-visible" : "device");
  return uint32_t(best);
}

VkCommandBuffer Device::allocate_command_buffer() {
  VkCommandBufferAllocateInfo info{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  info.commandPool = pool_;
  info.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  info.commandBufferCount = 1;
  VkCommandBuffer cmd;
  check_vk(vkAllocateCommandBuffers(device_, &info, &cmd), "vkAllocateCommandBuffers");
  return cmd;
}

void Device::free_command_buffer(VkCommandBuffer cmd) { vkFreeCommandBuffers(device_, pool_, 1, &cmd); }

VkCommandBuffer Device::begin_once() {
  VkCommandBuffer cmd = allocate_command_buffer();
  VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  check_vk(vkBeginCommandBuffer(cmd, &begin), "vkBeginCommandBuffer");
  return cmd;
}

void Device::end_once(VkCommandBuffer cmd) {
  check_vk(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
  submit_and_wait(cmd, "one-shot command buffer");
  free_command_buffer(cmd);
}

void Device::submit(VkCommandBuffer cmd, VkFence fence, const char* what) {
  VkSubmitInfo submit{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  submit.commandBufferCount = 1;
  submit.pCommandBuffers = &cmd;
  check_vk(vkResetFences(device_, 1, &fence), "vkResetFences");
  VkResult result = vkQueueSubmit(queue_, 1, &submit, fence);
  if (result != VK_SUCCESS) fail("Vulkan: submitting {} on '{}' failed: {}", what, profile_.name, vk_result_name(result));
}

bool Device::wait(VkFence fence, uint64_t timeout_ns, const char* what) {
  VkResult result = vkWaitForFences(device_, 1, &fence, VK_TRUE, timeout_ns);
  if (result == VK_TIMEOUT) return false;
  if (result != VK_SUCCESS) fail("Vulkan: waiting for {} on '{}' failed: {}", what, profile_.name, vk_result_name(result));
  return true;
}

VkFence Device::create_fence() {
  VkFenceCreateInfo info{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  VkFence fence = VK_NULL_HANDLE;
  check_vk(vkCreateFence(device_, &info, nullptr, &fence), "vkCreateFence");
  return fence;
}

void Device::submit_and_wait(VkCommandBuffer cmd, const char* what) {
  submit(cmd, fence_, what);
  wait(fence_, UINT64_MAX, what);
}

}  // namespace vkp
