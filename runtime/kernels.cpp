#include "runtime/kernels.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <thread>
#include <unistd.h>

#include "runtime/atomic_file.h"
#include "runtime/device.h"
#include "runtime/embedded_kernels.h"
#include "runtime/error.h"

namespace vkp {

namespace {

const EmbeddedKernel* find_kernel(const std::string& name) {
  for (size_t i = 0; i < kEmbeddedKernelCount; ++i)
    if (name == kEmbeddedKernels[i].name) return &kEmbeddedKernels[i];
  return nullptr;
}

std::string default_cache_dir() {
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return std::string(xdg) + "/vkpose";
  if (const char* home = std::getenv("HOME"); home && *home) return std::string(home) + "/.cache/vkpose";
  return {};
}

std::string uuid_hex(const std::array<uint8_t, VK_UUID_SIZE>& uuid) {
  std::string s;
  for (uint8_t b : uuid) s += fmt::format("{:02x}", b);
  return s;
}

// Kernels whose every buffer index is clamped or guarded by the kernel itself (and checked by the op harness's odd
// shapes), so the driver's bounds checks only cost time: on lavapipe each checked load is a per-lane branch.
bool bounds_proven(const std::string& name) {
  static const char* const proven[] = {"gemm/regtile", "gemm/regtile_texels", "gemm/tiled", "gemm/pad"};
  for (const char* p : proven)
    if (name == p) return true;
  return std::getenv("VKPOSE_ROBUSTNESS_ALL") != nullptr;  // experiments: every kernel unchecked
}

}  // namespace

bool Kernels::exists(const std::string& name) { return find_kernel(name) != nullptr; }

std::vector<std::string> Kernels::names() {
  std::vector<std::string> out;
  for (size_t i = 0; i < kEmbeddedKernelCount; ++i) out.push_back(kEmbeddedKernels[i].name);
  return out;
}

Kernels::Kernels(Device& device, bool use_cache_file) : device_(device) {
  const char* log = std::getenv("VKPOSE_COMPILE_LOG");
  log_ = log && *log && std::string(log) != "0";
  std::vector<char> initial;
  if (use_cache_file) {
    std::string dir = default_cache_dir();
    if (!dir.empty()) {
      const auto& p = device.profile();
      cache_path_ = fmt::format("{}/pipelines-{:04x}-{:04x}-{}.bin", dir, p.vendor_id, p.device_id,
                                uuid_hex(p.pipeline_cache_uuid));
      std::ifstream in(cache_path_, std::ios::binary);
      if (in) initial.assign(std::istreambuf_iterator<char>(in), {});
    }
  }
  VkPipelineCacheCreateInfo info{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  info.initialDataSize = initial.size();
  info.pInitialData = initial.empty() ? nullptr : initial.data();
  // A cache from another driver build is rejected by the driver header check; start empty then.
  if (vkCreatePipelineCache(device.handle(), &info, nullptr, &cache_) != VK_SUCCESS) {
    info.initialDataSize = 0;
    info.pInitialData = nullptr;
    check_vk(vkCreatePipelineCache(device.handle(), &info, nullptr, &cache_), "vkCreatePipelineCache");
  }
}

Kernels::~Kernels() {
  try {
    save_cache();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vkpose: could not save the pipeline cache: %s\n", e.what());
  }
  VkDevice dev = device_.handle();
  for (auto& [key, p] : pipelines_) vkDestroyPipeline(dev, p.pipeline, nullptr);
  for (auto& [n, l] : layouts_) {
    vkDestroyPipelineLayout(dev, l.pipeline_layout, nullptr);
    vkDestroyDescriptorSetLayout(dev, l.set_layout, nullptr);
  }
  for (auto& [n, m] : modules_) vkDestroyShaderModule(dev, m, nullptr);
  if (cache_) vkDestroyPipelineCache(dev, cache_, nullptr);
}

void Kernels::save_cache() {
  if (cache_path_.empty() || pipelines_.empty()) return;
  size_t size = 0;
  check_vk(vkGetPipelineCacheData(device_.handle(), cache_, &size, nullptr), "vkGetPipelineCacheData");
  std::vector<char> data(size);
  check_vk(vkGetPipelineCacheData(device_.handle(), cache_, &size, data.data()), "vkGetPipelineCacheData");
  std::filesystem::create_directories(std::filesystem::path(cache_path_).parent_path());
  write_file_atomically(cache_path_, std::string_view(data.data(), size));
}

const Kernels::Layout& Kernels::layout(uint32_t binding_count, uint32_t texel_mask) {
  auto it = layouts_.find({binding_count, texel_mask});
  if (it != layouts_.end()) return it->second;
  std::vector<VkDescriptorSetLayoutBinding> bindings(binding_count);
  for (uint32_t i = 0; i < binding_count; ++i) {
    VkDescriptorType type = texel_mask >> i & 1 ? VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    bindings[i] = {i, type, 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr};
  }
  VkDescriptorSetLayoutCreateInfo set_info{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  if (device_.use_push_descriptors()) set_info.flags = VK_DESCRIPTOR_SET_LAYOUT_CREATE_PUSH_DESCRIPTOR_BIT_KHR;
  set_info.bindingCount = binding_count;
  set_info.pBindings = bindings.data();
  Layout l;
  check_vk(vkCreateDescriptorSetLayout(device_.handle(), &set_info, nullptr, &l.set_layout),
           "vkCreateDescriptorSetLayout");
  VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, kMaxPushConstantBytes};
  VkPipelineLayoutCreateInfo info{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  info.setLayoutCount = 1;
  info.pSetLayouts = &l.set_layout;
  info.pushConstantRangeCount = 1;
  info.pPushConstantRanges = &range;
  check_vk(vkCreatePipelineLayout(device_.handle(), &info, nullptr, &l.pipeline_layout), "vkCreatePipelineLayout");
  return layouts_.emplace(std::make_pair(binding_count, texel_mask), l).first->second;
}

VkShaderModule Kernels::module(const std::string& name) {
  VkShaderModule& module = modules_[name];
  if (!module) {
    const EmbeddedKernel* k = find_kernel(name);
    if (!k) fail("kernel '{}' is not in the registry (is shaders/{}.comp present?)", name, name);
    VkShaderModuleCreateInfo info{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    info.codeSize = k->word_count * sizeof(uint32_t);
    info.pCode = k->words;
    check_vk(vkCreateShaderModule(device_.handle(), &info, nullptr, &module), "vkCreateShaderModule");
  }
  return module;
}

const Pipeline& Kernels::pipeline(const std::string& name, const std::vector<uint32_t>& spec, uint32_t binding_count,
                                  uint32_t texel_mask) {
  PipelineKey key{name, spec, binding_count, texel_mask};
  VkShaderModule shader;
  Pipeline p;
  {
    std::lock_guard lock(mutex_);
    auto it = pipelines_.find(key);
    if (it != pipelines_.end()) return it->second;
    shader = module(name);
    const Layout& l = layout(binding_count, texel_mask);
    p.layout = l.pipeline_layout;
    p.set_layout = l.set_layout;
  }
  // Compiled without the lock, so prepare()'s threads run the driver's compiler side by side (the pipeline
  // cache is internally synchronized).
  std::vector<VkSpecializationMapEntry> entries(spec.size());
  for (uint32_t i = 0; i < spec.size(); ++i) entries[i] = {i, i * 4u, 4};
  VkSpecializationInfo spec_info{uint32_t(entries.size()), entries.data(), spec.size() * 4, spec.data()};
  VkComputePipelineCreateInfo info{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  info.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
  info.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  info.stage.module = shader;
  info.stage.pName = "main";
  info.stage.pSpecializationInfo = spec.empty() ? nullptr : &spec_info;
  info.layout = p.layout;
  VkPipelineRobustnessCreateInfoEXT robustness{VK_STRUCTURE_TYPE_PIPELINE_ROBUSTNESS_CREATE_INFO_EXT};
  if (device_.unchecked_pipelines() && bounds_proven(name)) {
    robustness.storageBuffers = VK_PIPELINE_ROBUSTNESS_BUFFER_BEHAVIOR_DISABLED_EXT;
    robustness.uniformBuffers = VK_PIPELINE_ROBUSTNESS_BUFFER_BEHAVIOR_DISABLED_EXT;
    robustness.vertexInputs = VK_PIPELINE_ROBUSTNESS_BUFFER_BEHAVIOR_DEVICE_DEFAULT_EXT;
    robustness.images = VK_PIPELINE_ROBUSTNESS_IMAGE_BEHAVIOR_DEVICE_DEFAULT_EXT;
    info.pNext = &robustness;
  }
  const auto t0 = std::chrono::steady_clock::now();
  VkResult result = vkCreateComputePipelines(device_.handle(), cache_, 1, &info, nullptr, &p.pipeline);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (result != VK_SUCCESS) fail("creating the pipeline for kernel '{}' failed: {}", name, vk_result_name(result));
  std::lock_guard lock(mutex_);
  auto [it, inserted] = pipelines_.emplace(std::move(key), p);
  if (!inserted) {
    vkDestroyPipeline(device_.handle(), p.pipeline, nullptr);  // another thread made the same one
    return it->second;
  }
  ++stats_.pipelines;
  stats_.seconds += seconds;
  if (log_) {
    std::string constants;
    for (uint32_t v : spec) constants += fmt::format("{}{}", constants.empty() ? "" : ",", v);
    std::fprintf(stderr, "vkpose: compiled %s [%s] in %.3f s\n", name.c_str(), constants.c_str(), seconds);
  }
  return it->second;
}

void Kernels::prepare(const std::vector<PipelineKey>& keys, unsigned threads) {
  std::vector<const PipelineKey*> missing;
  {
    std::lock_guard lock(mutex_);
    std::set<PipelineKey> seen;
    for (const PipelineKey& k : keys)
      if (!pipelines_.count(k) && seen.insert(k).second) missing.push_back(&k);
  }
  if (missing.empty()) return;
  if (threads == 0) threads = std::clamp(std::thread::hardware_concurrency(), 1u, 8u);
  threads = std::min<unsigned>(threads, unsigned(missing.size()));
  std::atomic<size_t> next{0};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  auto work = [&] {
    for (size_t i = next++; i < missing.size(); i = next++) {
      try {
        pipeline(missing[i]->name, missing[i]->spec, missing[i]->binding_count, missing[i]->texel_mask);
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!first_error) first_error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  if (first_error) std::rethrow_exception(first_error);
}

CompileStats Kernels::compile_stats() {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace vkp
