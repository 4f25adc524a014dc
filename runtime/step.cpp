#include "runtime/step.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <utility>

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/kernels.h"
#include "runtime/planner.h"
#include "runtime/recorder.h"

namespace vkp {

CompiledStep::CompiledStep(Graph& graph, bool profile) : graph_(&graph), profile_(profile) {
  if (profile_ && !graph.device().profile().timestamps)
    fail("--profile: device '{}' has no compute timestamps", graph.device().profile().name);
  plan_memory();
  record();
}

CompiledStep::CompiledStep(CompiledStep&& other) noexcept
    : graph_(other.graph_),
      profile_(other.profile_),
      arena_(std::move(other.arena_)),
      cmd_(std::exchange(other.cmd_, VK_NULL_HANDLE)),
      descriptor_pool_(std::exchange(other.descriptor_pool_, VK_NULL_HANDLE)),
      query_pool_(std::exchange(other.query_pool_, VK_NULL_HANDLE)),
      stats_(other.stats_),
      runs_(other.runs_) {}

CompiledStep::~CompiledStep() {
  if (!graph_) return;
  Device& dev = graph_->device();
  if (cmd_) dev.free_command_buffer(cmd_);
  if (descriptor_pool_) vkDestroyDescriptorPool(dev.handle(), descriptor_pool_, nullptr);
  if (query_pool_) vkDestroyQueryPool(dev.handle(), query_pool_, nullptr);
}

void CompiledStep::plan_memory() {
  Graph& g = *graph_;
  Device& dev = g.device();
  ParameterStore& store = g.parameters();
  store.materialize(dev);
  const size_t n_nodes = g.nodes().size();

  std::vector<LiveRange> ranges;
  std::vector<int> range_of(g.tensor_count(), -1);
  for (size_t id = 0; id < g.tensor_count(); ++id) {
    TensorInfo& t = g.info(int(id));
    if (t.view_of >= 0) continue;
    switch (t.role) {
      case TensorRole::Parameter: {
        const auto& e = store.entry(t.parameter);
        t.slice = {&store.values(), (e.offset + uint64_t(t.block_offset)) * 4, t.bytes()};
        break;
      }
      case TensorRole::Input:
      case TensorRole::Constant:
        t.slice = g.persistent_->allocate(t.bytes(), t.name);
        if (t.role == TensorRole::Constant) t.slice.buffer->write(t.slice.offset, t.constant_data.data(), t.bytes());
        break;
      case TensorRole::Gradient:
      case TensorRole::State:
        if (!t.slice.buffer) fail("tensor '{}' ({}) has no storage", t.name, int(t.role));
        break;
      case TensorRole::Temporary:
        range_of[id] = int(ranges.size());
        ranges.push_back({int(id), t.bytes(), SIZE_MAX, 0});
        break;
    }
  }
  // Lifetimes: from the first node touching a tensor (or its views) to the last; retained ones to the end.
  auto touch = [&](int id, size_t node) {
    int root = g.info(id).view_of >= 0 ? g.info(id).view_of : id;
    int r = range_of[size_t(root)];
    if (r < 0) return;
    ranges[size_t(r)].first = std::min(ranges[size_t(r)].first, node);
    ranges[size_t(r)].last = std::max(ranges[size_t(r)].last, node);
  };
  for (size_t i = 0; i < n_nodes; ++i)
    for (const Binding& b : g.nodes()[i].bindings) touch(b.tensor, i);
  for (size_t id = 0; id < g.tensor_count(); ++id)
    if (g.info(int(id)).retained) {
      touch(int(id), n_nodes);
      touch(int(id), 0);
    }
  std::vector<LiveRange> used;
  for (const LiveRange& r : ranges)
    if (r.first != SIZE_MAX) used.push_back(r);
  for (const LiveRange& r : used) check_binding_range(dev, r.bytes, g.info(r.tensor).name);

  MemoryPlan plan = plan_memory_offsets(used, storage_alignment(dev));
  stats_.arena_bytes = plan.arena_bytes;
  stats_.unplanned_bytes = plan.unplanned_bytes;
  arena_ = std::make_unique<DeviceBuffer>(dev, std::max<uint64_t>(plan.arena_bytes, 16), "step arena");
  for (size_t i = 0; i < used.size(); ++i)
    g.info(used[i].tensor).slice = {arena_.get(), plan.offsets[i], used[i].bytes};
}

void CompiledStep::record() {
  Graph& g = *graph_;
  Device& dev = g.device();
  const auto& nodes = g.nodes();
  stats_.nodes = nodes.size();
  if (!dev.use_push_descriptors()) {
    uint32_t max_bindings = 1;
    for (const Node& n : nodes) max_bindings = std::max(max_bindings, uint32_t(n.bindings.size()));
    descriptor_pool_ = create_descriptor_pool(dev, uint32_t(nodes.size()), max_bindings);
  }
  if (profile_) {
    VkQueryPoolCreateInfo info{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    info.queryType = VK_QUERY_TYPE_TIMESTAMP;
    info.queryCount = uint32_t(nodes.size() + 1);
    check_vk(vkCreateQueryPool(dev.handle(), &info, nullptr, &query_pool_), "vkCreateQueryPool");
  }
  std::vector<PipelineKey> keys;
  for (const Node& n : nodes) keys.push_back({n.kernel, n.spec, uint32_t(n.bindings.size())});
  dev.kernels().prepare(keys);
  cmd_ = dev.allocate_command_buffer();
  VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  check_vk(vkBeginCommandBuffer(cmd_, &begin), "vkBeginCommandBuffer");
  // Orders this replay after the previous one's writes (earlier submissions are in the first scope).
  full_barrier(cmd_);
  if (profile_) {
    vkCmdResetQueryPool(cmd_, query_pool_, 0, uint32_t(nodes.size() + 1));
    vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, query_pool_, 0);
  }
  HazardTracker hazards;
  for (size_t i = 0; i < nodes.size(); ++i) {
    const Node& node = nodes[i];
    std::vector<ResolvedBinding> bindings;
    try {
      for (const Binding& b : node.bindings) bindings.push_back(resolve_binding(g, b));
    } catch (const Error& e) {
      fail("{}: {}", node.op, e.what());
    }
    if (hazards.conflicts(bindings)) {
      full_barrier(cmd_);
      hazards.clear();
      ++stats_.barriers;
    }
    hazards.add(bindings);
    record_dispatch(dev, cmd_, node, bindings, descriptor_pool_);
    if (profile_) vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, query_pool_, uint32_t(i + 1));
  }
  host_read_barrier(cmd_);
  check_vk(vkEndCommandBuffer(cmd_), "vkEndCommandBuffer");
}

static const TensorInfo& input_info(Graph& g, Tensor t) {
  const TensorInfo& info = g.info(t);
  if (info.role != TensorRole::Input) fail("upload: tensor '{}' is not an input of the graph", info.name);
  return info;
}

void CompiledStep::upload(const std::string& input, const std::vector<float>& data) {
  for (size_t id = 0; id < graph_->tensor_count(); ++id) {
    const TensorInfo& t = graph_->info(int(id));
    if (t.role == TensorRole::Input && t.name == input && !t.host_fill) return upload(graph_->tensor(int(id)), data);
  }
  fail("upload: the graph has no input named '{}'", input);
}

void CompiledStep::upload(Tensor input, const std::vector<float>& data) {
  const TensorInfo& t = input_info(*graph_, input);
  if (int64_t(data.size()) != numel(t.shape))
    fail("upload of input '{}': {} values given, shape {} needs {}", t.name, data.size(), shape_str(t.shape),
         numel(t.shape));
  t.slice.buffer->write(t.slice.offset, data.data(), t.bytes());
}

void CompiledStep::upload_int(Tensor input, const std::vector<int32_t>& data) {
  const TensorInfo& t = input_info(*graph_, input);
  if (int64_t(data.size()) != numel(t.shape))
    fail("upload of input '{}': {} values given, shape {} needs {}", t.name, data.size(), shape_str(t.shape),
         numel(t.shape));
  t.slice.buffer->write(t.slice.offset, data.data(), t.bytes());
}

void CompiledStep::run() {
  Graph& g = *graph_;
  g.eager_step_ = uint32_t(runs_);
  std::vector<uint8_t> bytes;
  for (size_t id = 0; id < g.tensor_count(); ++id) {
    const TensorInfo& t = g.info(int(id));
    if (!t.host_fill) continue;
    bytes.assign(t.bytes(), 0);
    t.host_fill(bytes.data());
    t.slice.buffer->write(t.slice.offset, bytes.data(), bytes.size());
  }
  g.device().submit_and_wait(cmd_, "the recorded step");
  ++runs_;
}

void CompiledStep::check_readable(Tensor t) const {
  const TensorInfo& info = graph_->info(t);
  int root = info.view_of >= 0 ? info.view_of : t.id();
  const TensorInfo& base = graph_->info(root);
  if (base.role == TensorRole::Temporary && !base.retained && !info.retained)
    fail("read: '{}' is a temporary whose memory the planner reuses; call graph.retain() on it before compile()",
         info.name);
}

std::vector<float> CompiledStep::read(Tensor t) const {
  check_readable(t);
  std::vector<float> out(size_t(t.numel()));
  Slice s = resolve_slice(*graph_, t.id());
  s.buffer->read(s.offset, out.data(), s.bytes);
  return out;
}

float CompiledStep::read_scalar(Tensor t) const {
  if (t.numel() != 1) fail("read_scalar: '{}' has shape {}", t.name(), shape_str(t.shape()));
  return read(t)[0];
}

std::vector<OpTime> CompiledStep::profile() const {
  if (!profile_) fail("profile(): compile the step with profile = true (--profile)");
  if (runs_ == 0) fail("profile(): run the step first");
  const auto& nodes = graph_->nodes();
  std::vector<uint64_t> ticks(nodes.size() + 1);
  check_vk(vkGetQueryPoolResults(graph_->device().handle(), query_pool_, 0, uint32_t(ticks.size()),
                                 ticks.size() * sizeof(uint64_t), ticks.data(), sizeof(uint64_t),
                                 VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
           "vkGetQueryPoolResults");
  double ns_per_tick = graph_->device().profile().timestamp_period_ns;
  std::map<std::string, OpTime> by_op;
  for (size_t i = 0; i < nodes.size(); ++i) {
    OpTime& t = by_op[nodes[i].op];
    t.op = nodes[i].op;
    t.dispatches++;
    t.total_ms += double(ticks[i + 1] - ticks[i]) * ns_per_tick * 1e-6;
  }
  std::vector<OpTime> out;
  for (auto& [name, t] : by_op) out.push_back(t);
  std::sort(out.begin(), out.end(), [](const OpTime& a, const OpTime& b) { return a.total_ms > b.total_ms; });
  return out;
}

double CompiledStep::device_ms() const {
  double total = 0;
  for (const OpTime& t : profile()) total += t.total_ms;
  return total;
}

std::string CompiledStep::format_profile(const std::vector<OpTime>& times) {
  double total = 0;
  for (const auto& t : times) total += t.total_ms;
  std::string s = fmt::format("{:<28} {:>10} {:>12} {:>8}\n", "op", "dispatches", "total ms", "share");
  for (const auto& t : times)
    s += fmt::format("{:<28} {:>10} {:>12.3f} {:>7.1f}%\n", t.op, t.dispatches, t.total_ms,
                     total > 0 ? 100.0 * t.total_ms / total : 0.0);
  s += fmt::format("{:<28} {:>10} {:>12.3f}\n", "total", "", total);
  return s;
}

}  // namespace vkp
