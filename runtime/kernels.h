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

// What a dispatch needs compiled: the kernel, its specialization constants, its binding count and which
// bindings are texel buffers (bit i: binding i) rather than storage buffers.
struct PipelineKey {
  std::string name;
  std::vector<uint32_t> spec;
  uint32_t binding_count = 0;
  uint32_t texel_mask = 0;
  bool operator<(const PipelineKey& o) const {
    return std::tie(name, spec, binding_count, texel_mask) < std::tie(o.name, o.spec, o.binding_count, o.texel_mask);
  }
};

// Pipeline creation so far: how many this process compiled (cache misses of this registry; the driver's
// pipeline cache may still have served them) and the wall time spent in vkCreateComputePipelines.
struct CompileStats {
  size_t pipelines = 0;
  double seconds = 0;
};

class Kernels {
 public:
  Kernels(Device& device, bool use_cache_file);
  ~Kernels();
  Kernels(const Kernels&) = delete;
  Kernels& operator=(const Kernels&) = delete;

  // The pipeline for kernel `name` with specialization constants 0..spec.size()-1 set to `spec`.
  const Pipeline& pipeline(const std::string& name, const std::vector<uint32_t>& spec, uint32_t binding_count,
                           uint32_t texel_mask = 0);
  // Creates every pipeline of `keys` not yet created, on up to `threads` threads (0: one per core, at most 8).
  // CompiledStep calls it before recording, so a graph's kernels compile in parallel (LLVM on lavapipe takes
  // from milliseconds to seconds per variant). Rethrows the first failure.
  void prepare(const std::vector<PipelineKey>& keys, unsigned threads = 0);
  CompileStats compile_stats();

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
  const Layout& layout(uint32_t binding_count, uint32_t texel_mask);
  VkShaderModule module(const std::string& name);  // with mutex_ held

  Device& device_;
  VkPipelineCache cache_ = VK_NULL_HANDLE;
  std::string cache_path_;
  std::mutex mutex_;
  std::map<std::string, VkShaderModule> modules_;
  std::map<std::pair<uint32_t, uint32_t>, Layout> layouts_;  // by (binding count, texel mask)
  std::map<PipelineKey, Pipeline> pipelines_;
  CompileStats stats_;
  bool log_ = false;  // VKPOSE_COMPILE_LOG=1: one line per pipeline created, with its time
};

}  // namespace vkp
