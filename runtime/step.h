#pragma once
// A compiled training (or evaluation) step: memory planned, command buffer recorded once, replayed by run().
#include <vulkan/vulkan.h>

#include <memory>
#include <string>
#include <vector>

#include "runtime/memory.h"
#include "runtime/tensor.h"

namespace vkp {

class Graph;

struct OpTime {
  std::string op;
  int dispatches = 0;
  double total_ms = 0;
};

struct StepStats {
  size_t nodes = 0;
  size_t barriers = 0;
  uint64_t arena_bytes = 0;         // planned temporaries
  uint64_t unplanned_bytes = 0;     // what the temporaries would take without reuse
};

class CompiledStep {
 public:
  CompiledStep(Graph& graph, bool profile);
  ~CompiledStep();
  CompiledStep(CompiledStep&&) noexcept;
  CompiledStep(const CompiledStep&) = delete;
  CompiledStep& operator=(const CompiledStep&) = delete;

  void upload(const std::string& input, const std::vector<float>& data);
  void upload(Tensor input, const std::vector<float>& data);
  void upload_int(Tensor input, const std::vector<int32_t>& data);
  void run();
  std::vector<float> read(Tensor t) const;
  float read_scalar(Tensor t) const;

  const StepStats& stats() const { return stats_; }
  uint64_t runs() const { return runs_; }
  // Sets the run index the step counter (dropout's random stream) continues from, when resuming.
  void set_runs(uint64_t runs) { runs_ = runs; }
  // Device time per op over the last run, sorted by total (needs compile(profile = true)).
  std::vector<OpTime> profile() const;
  double device_ms() const;  // last run, from timestamps
  static std::string format_profile(const std::vector<OpTime>& times);

 private:
  void plan_memory();
  void record();
  void check_readable(Tensor t) const;

  Graph* graph_;
  bool profile_;
  std::unique_ptr<DeviceBuffer> arena_;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkDescriptorPool descriptor_pool_ = VK_NULL_HANDLE;
  VkQueryPool query_pool_ = VK_NULL_HANDLE;
  StepStats stats_;
  uint64_t runs_ = 0;
};

}  // namespace vkp
