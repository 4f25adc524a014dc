#pragma once
// The kernel registry: SPIR-V embedded at build time, pipelines created lazily per specialization,
// and one VkPipelineCache kept on disk per device (keyed by its pipelineCacheUUID).
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

namespace vkp {

class Device;

// Every kernel uses descriptor set 0 with bindings 0..n-1 (all storage buffers) and up to 128 bytes of
// push constants, the minimum every Vulkan device guarantees.
constexpr uint32_t kMaxPushConstantBytes = 128;

struct Pipeline {
  VkPipeline pipeline = VK_NULL_HANDLE;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkDescriptorSetLayout set_layout = VK_NULL_HANDLE;
};

class Kernels {
 public:
  Kernels(Device& device, bool use_cache_file);
  ~Kernels();
  Kernels(const Kernels&) = delete;
  Kernels& operator=(const Kernels&) = delete;

  // The pipeline for kernel `name` with specialization constants 0..spec.size()-1 set to `spec`.
  const Pipeline& pipeline(const std::string& name, const std::vector<uint32_t>& spec, uint32_t binding_count);
  VkDescriptorSetLayout set_layout(uint32_t binding_count);

  static bool exists(const std::string& name);
  static std::vector<std::string> names();
  void save_cache();
  std::string cache_path() const { return cache_path_; }
  size_t pipelines_created() const { return pipelines_.size(); }

 private:
  struct Layout {
    VkDescriptorSetLayout set_layout = VK_NULL_HANDLE;
    VkPipelineLayout pipeline_layout = VK_NULL_HANDLE;
  };
  const Layout& layout(uint32_t binding_count);

  Device& device_;
  VkPipelineCache cache_ = VK_NULL_HANDLE;
  std::string cache_path_;
  std::mutex mutex_;
  std::map<std::string, VkShaderModule> modules_;
  std::map<uint32_t, Layout> layouts_;
  std::map<std::tuple<std::string, std::vector<uint32_t>, uint32_t>, Pipeline> pipelines_;
};

}  // namespace vkp
