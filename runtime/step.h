#pragma once
// A compiled training (or evaluation) step: memory planned, command buffer recorded once, replayed by run().
// In a data-parallel job (runtime/distributed.h) a training step is recorded as several command buffers, once:
// the backward pass split where gradient buckets become final, and the optimizer. run() submits the backward
// parts together, starts each bucket's all-reduce as its part finishes, and runs the optimizer on the averages.
#include <vulkan/vulkan.h>

#include <memory>
#include <string>
#include <vector>

#include "runtime/gradient_sync.h"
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
  size_t command_buffers = 1;       // more than one when the step all-reduces its gradients
  size_t gradient_buckets = 0;
  uint64_t gradient_floats = 0;     // in those buckets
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
  // Data-parallel steps: how long the last run waited for the gradient all-reduce after its backward pass ended
  // (the communication that overlap did not hide), in ms; 0 for a step of one command buffer.
  double exposed_allreduce_ms() const { return exposed_allreduce_ms_; }
  static std::string format_profile(const std::vector<OpTime>& times);

 private:
  // One recorded command buffer: nodes [first_node, end_node).
  struct Segment {
    size_t first_node = 0, end_node = 0;
    VkCommandBuffer cmd = VK_NULL_HANDLE;
    VkFence fence = VK_NULL_HANDLE;
    std::vector<size_t> buckets;          // gradient buckets final once this segment has run
    std::vector<size_t> averages_before;  // Graph::rank_averages() to do on the host before this segment runs
  };
  // Where an averaged tensor's bytes are on the host: the tensor itself when mapped, else its staging copy.
  struct AveragedTensor {
    int tensor = -1;
    uint64_t staging_offset = 0;
  };
  void plan_memory();
  void plan_segments();
  void record();
  void record_segment(size_t index);
  void run_split();
  bool host_work_before(size_t segment) const;
  void do_host_work_before(size_t segment);
  float* gradient_host_pointer() const;
  float* host_pointer(const AveragedTensor& t) const;
  void check_readable(Tensor t) const;
  uint32_t query_of_node(size_t node) const;

  Graph* graph_;
  bool profile_;
  std::unique_ptr<DeviceBuffer> arena_;
  std::vector<Segment> segments_;
  GradientSyncPlan sync_;
  size_t optimizer_segment_ = 0;                // the first segment after the all-reduce
  std::unique_ptr<DeviceBuffer> grad_staging_;  // the gradients' host copy when device memory is not mapped
  std::vector<std::vector<AveragedTensor>> averaged_;  // per Graph::rank_averages() entry
  std::unique_ptr<DeviceBuffer> average_staging_;
  bool in_flight_ = false;
  double exposed_allreduce_ms_ = 0;
  VkDescriptorPool descriptor_pool_ = VK_NULL_HANDLE;
  VkQueryPool query_pool_ = VK_NULL_HANDLE;
  StepStats stats_;
  uint64_t runs_ = 0;
};

}  // namespace vkp
