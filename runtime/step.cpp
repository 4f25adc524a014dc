#include "runtime/step.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <map>
#include <numeric>
#include <utility>

#include "runtime/device.h"
#include "runtime/distributed.h"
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
      segments_(std::move(other.segments_)),
      sync_(std::move(other.sync_)),
      optimizer_segment_(other.optimizer_segment_),
      grad_staging_(std::move(other.grad_staging_)),
      averaged_(std::move(other.averaged_)),
      average_staging_(std::move(other.average_staging_)),
      in_flight_(other.in_flight_),
      exposed_allreduce_ms_(other.exposed_allreduce_ms_),
      descriptor_pool_(std::exchange(other.descriptor_pool_, VK_NULL_HANDLE)),
      query_pool_(std::exchange(other.query_pool_, VK_NULL_HANDLE)),
      stats_(other.stats_),
      runs_(other.runs_) {
  other.segments_.clear();
}

CompiledStep::~CompiledStep() {
  if (!graph_) return;
  Device& dev = graph_->device();
  // A split step that failed halfway (an all-reduce that timed out) may still have parts on the queue.
  if (in_flight_) vkDeviceWaitIdle(dev.handle());
  for (Segment& s : segments_) {
    if (s.cmd) dev.free_command_buffer(s.cmd);
    if (s.fence) vkDestroyFence(dev.handle(), s.fence, nullptr);
  }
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

namespace {

void memory_barrier(VkCommandBuffer cmd, VkPipelineStageFlags src_stage, VkAccessFlags src_access,
                    VkPipelineStageFlags dst_stage, VkAccessFlags dst_access) {
  VkMemoryBarrier barrier{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  barrier.srcAccessMask = src_access;
  barrier.dstAccessMask = dst_access;
  vkCmdPipelineBarrier(cmd, src_stage, dst_stage, 0, 1, &barrier, 0, nullptr, 0, nullptr);
}

}  // namespace

// One segment, unless this rank averages with others (or a test asks for the split on one rank): then the
// backward pass ends a segment wherever a bucket becomes final (with overlap) or once (without), the optimizer's
// nodes start one, and so does every node before which the graph averages tensors across the ranks.
void CompiledStep::plan_segments() {
  Graph& g = *graph_;
  Device& dev = g.device();
  const size_t n = g.nodes().size();
  const GradientSyncOptions& options = World::get().gradient_sync;
  const bool parallel = World::get().distributed() || options.force_split;
  if (parallel && g.sync_gradients) sync_ = plan_gradient_sync(g, uint64_t(options.bucket_mb * 1024 * 1024));
  const std::vector<Graph::RankAverage> none;
  const std::vector<Graph::RankAverage>& averages = parallel ? g.rank_averages() : none;
  if (sync_.buckets.empty() && averages.empty()) {
    segments_.push_back({0, n});
    return;
  }
  std::vector<size_t> ends = {n};
  if (!sync_.buckets.empty()) {
    if (options.overlap)
      for (const GradientBucket& b : sync_.buckets) ends.push_back(b.ready_after + 1);
    ends.push_back(sync_.sync_node);
  }
  for (const Graph::RankAverage& a : averages) ends.push_back(a.before_node);
  std::sort(ends.begin(), ends.end());
  ends.erase(std::unique(ends.begin(), ends.end()), ends.end());
  size_t first = 0;
  for (size_t end : ends)
    if (end > first || (end == 0 && segments_.empty())) {
      segments_.push_back({first, end});
      first = end;
    }
  // A segment must start wherever host work happens, even after the last node.
  const bool optimizer_at_end = !sync_.buckets.empty() && sync_.sync_node == n;
  if (optimizer_at_end ||
      std::any_of(averages.begin(), averages.end(), [n](const Graph::RankAverage& a) { return a.before_node == n; }))
    segments_.push_back({n, n});
  auto starting_at = [&](size_t node) {  // the last one, should an empty one start there too
    for (size_t k = segments_.size(); k-- > 0;)
      if (segments_[k].first_node == node) return k;
    fail("CompiledStep: no part of the step starts at node {}", node);
  };
  optimizer_segment_ = sync_.buckets.empty() ? SIZE_MAX : starting_at(sync_.sync_node);
  for (size_t b = 0; b < sync_.buckets.size(); ++b)
    for (Segment& s : segments_)
      if (s.end_node > sync_.buckets[b].ready_after) {
        s.buckets.push_back(b);
        break;
      }
  // The averaged tensors' host side: the tensor's own memory when mapped, else a staging copy.
  uint64_t staging_bytes = 0;
  averaged_.resize(averages.size());
  for (size_t a = 0; a < averages.size(); ++a) {
    segments_[starting_at(averages[a].before_node)].averages_before.push_back(a);
    for (int id : averages[a].tensors) {
      averaged_[a].push_back({id, staging_bytes});
      staging_bytes += align_up(g.info(id).bytes(), 16);
    }
  }
  bool mapped = true;
  for (const auto& list : averaged_)
    for (const AveragedTensor& t : list) mapped = mapped && resolve_slice(g, t.tensor).buffer->direct_pointer();
  if (!mapped) average_staging_ = std::make_unique<DeviceBuffer>(dev, staging_bytes, "rank-average staging", true);
  if (!sync_.buckets.empty() && !g.parameters().grads().direct_pointer())
    grad_staging_ = std::make_unique<DeviceBuffer>(dev, g.parameters().grads().size(), "gradient staging", true);
  for (Segment& s : segments_) s.fence = dev.create_fence();
  stats_.gradient_buckets = sync_.buckets.size();
  for (const GradientBucket& b : sync_.buckets) stats_.gradient_floats += b.floats;
}

// Timestamp queries: each segment writes one at its start, then one after each of its nodes.
uint32_t CompiledStep::query_of_node(size_t node) const {
  size_t k = 0;
  while (segments_[k].end_node <= node) ++k;
  return uint32_t(node + k + 1);
}

void CompiledStep::record() {
  Graph& g = *graph_;
  Device& dev = g.device();
  const auto& nodes = g.nodes();
  stats_.nodes = nodes.size();
  plan_segments();
  stats_.command_buffers = segments_.size();
  if (!dev.use_push_descriptors()) {
    uint32_t max_bindings = 1;
    for (const Node& n : nodes) max_bindings = std::max(max_bindings, uint32_t(n.bindings.size()));
    descriptor_pool_ = create_descriptor_pool(dev, uint32_t(nodes.size()), max_bindings);
  }
  if (profile_) {
    VkQueryPoolCreateInfo info{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    info.queryType = VK_QUERY_TYPE_TIMESTAMP;
    info.queryCount = uint32_t(nodes.size() + segments_.size());
    check_vk(vkCreateQueryPool(dev.handle(), &info, nullptr, &query_pool_), "vkCreateQueryPool");
  }
  std::vector<PipelineKey> keys;
  for (const Node& n : nodes) keys.push_back({n.kernel, n.spec, uint32_t(n.bindings.size()), texel_mask(n)});
  dev.kernels().prepare(keys);
  for (size_t k = 0; k < segments_.size(); ++k) record_segment(k);
}

void CompiledStep::record_segment(size_t index) {
  Graph& g = *graph_;
  Device& dev = g.device();
  const auto& nodes = g.nodes();
  Segment& seg = segments_[index];
  const VkBuffer grads = g.parameters().grads().handle();
  auto copy_buckets = [&](VkCommandBuffer cmd, const std::vector<size_t>& buckets, bool to_staging) {
    std::vector<VkBufferCopy> regions;
    for (size_t b : buckets) {
      const GradientBucket& bucket = sync_.buckets[b];
      regions.push_back({bucket.first_float * 4, bucket.first_float * 4, bucket.floats * 4});
    }
    if (to_staging)
      vkCmdCopyBuffer(cmd, grads, grad_staging_->handle(), uint32_t(regions.size()), regions.data());
    else
      vkCmdCopyBuffer(cmd, grad_staging_->handle(), grads, uint32_t(regions.size()), regions.data());
  };

  VkCommandBuffer cmd = seg.cmd = dev.allocate_command_buffer();
  VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  check_vk(vkBeginCommandBuffer(cmd, &begin), "vkBeginCommandBuffer");
  // Orders this replay after the previous one's writes (earlier submissions are in the first scope).
  full_barrier(cmd);
  if (grad_staging_ && index == optimizer_segment_) {  // the averaged gradients back from the host
    std::vector<size_t> all(sync_.buckets.size());
    std::iota(all.begin(), all.end(), size_t(0));
    memory_barrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                   VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_WRITE_BIT);
    copy_buckets(cmd, all, false);
    full_barrier(cmd);
  }
  if (average_staging_ && !seg.averages_before.empty()) {  // the averaged tensors back from the host
    memory_barrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                   VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_WRITE_BIT);
    for (size_t a : seg.averages_before)
      for (const AveragedTensor& t : averaged_[a]) {
        const Slice slice = resolve_slice(g, t.tensor);
        VkBufferCopy region{t.staging_offset, slice.offset, slice.bytes};
        vkCmdCopyBuffer(cmd, average_staging_->handle(), slice.buffer->handle(), 1, &region);
      }
    full_barrier(cmd);
  }
  if (profile_) {
    const uint32_t first_query = uint32_t(seg.first_node + index);
    vkCmdResetQueryPool(cmd, query_pool_, first_query, uint32_t(seg.end_node - seg.first_node + 1));
    vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, query_pool_, first_query);
  }
  HazardTracker hazards;
  for (size_t i = seg.first_node; i < seg.end_node; ++i) {
    const Node& node = nodes[i];
    std::vector<ResolvedBinding> bindings;
    try {
      for (const Binding& b : node.bindings) bindings.push_back(resolve_binding(g, b));
    } catch (const Error& e) {
      fail("{}: {}", node.op, e.what());
    }
    if (hazards.conflicts(bindings)) {
      full_barrier(cmd);
      hazards.clear();
      ++stats_.barriers;
    }
    hazards.add(bindings);
    record_dispatch(dev, cmd, node, bindings, descriptor_pool_);
    if (profile_)
      vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, query_pool_, uint32_t(i + index + 1));
  }
  if (grad_staging_ && !seg.buckets.empty()) {  // the final buckets out to the host
    memory_barrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_ACCESS_SHADER_WRITE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_READ_BIT);
    copy_buckets(cmd, seg.buckets, true);
    memory_barrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_HOST_BIT,
                   VK_ACCESS_HOST_READ_BIT | VK_ACCESS_HOST_WRITE_BIT);
  }
  // The tensors the next segment's host work averages, out to the host.
  if (average_staging_ && index + 1 < segments_.size() && !segments_[index + 1].averages_before.empty()) {
    memory_barrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_ACCESS_SHADER_WRITE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_READ_BIT);
    for (size_t a : segments_[index + 1].averages_before)
      for (const AveragedTensor& t : averaged_[a]) {
        const Slice slice = resolve_slice(g, t.tensor);
        VkBufferCopy region{slice.offset, t.staging_offset, slice.bytes};
        vkCmdCopyBuffer(cmd, slice.buffer->handle(), average_staging_->handle(), 1, &region);
      }
    memory_barrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_HOST_BIT,
                   VK_ACCESS_HOST_READ_BIT | VK_ACCESS_HOST_WRITE_BIT);
  }
  host_read_barrier(cmd);
  check_vk(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
}

float* CompiledStep::gradient_host_pointer() const {
  void* p = grad_staging_ ? grad_staging_->direct_pointer() : graph_->parameters().grads().direct_pointer();
  return static_cast<float*>(p);
}

float* CompiledStep::host_pointer(const AveragedTensor& t) const {
  if (average_staging_)
    return reinterpret_cast<float*>(static_cast<char*>(average_staging_->direct_pointer()) + t.staging_offset);
  const Slice s = resolve_slice(*graph_, t.tensor);
  return reinterpret_cast<float*>(static_cast<char*>(s.buffer->direct_pointer()) + s.offset);
}

bool CompiledStep::host_work_before(size_t segment) const {
  return segment == optimizer_segment_ || !segments_[segment].averages_before.empty();
}

// Before the optimizer: every bucket's all-reduce finished and the sums divided by the ranks. Before a segment
// after an average point: those tensors averaged (blocking: the segment reads them).
void CompiledStep::do_host_work_before(size_t segment) {
  World& world = World::get();
  const float scale = 1.0f / float(world.size());
  if (segment == optimizer_segment_) {
    const auto backward_done = std::chrono::steady_clock::now();
    world.finish(fmt::format("the gradient all-reduce of step {}", runs_ + 1));
    exposed_allreduce_ms_ =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - backward_done).count();
    if (world.distributed()) {
      float* host = gradient_host_pointer();
      for (const GradientBucket& bucket : sync_.buckets) {
        float* p = host + bucket.first_float;
        for (uint64_t i = 0; i < bucket.floats; ++i) p[i] *= scale;
      }
    }
  }
  for (size_t a : segments_[segment].averages_before)
    for (const AveragedTensor& t : averaged_[a]) {
      const TensorInfo& info = graph_->info(t.tensor);
      float* p = host_pointer(t);
      const size_t count = size_t(info.bytes() / 4);
      world.sum(p, count, fmt::format("averaging '{}' across the ranks in step {}", info.name, runs_ + 1));
      if (world.distributed())
        for (size_t i = 0; i < count; ++i) p[i] *= scale;
    }
}

// Runs of segments without host work between them go to the queue at once; as each finishes, the all-reduces of
// the buckets it completed start, and MPI is driven while the device computes the next. Host work (the averages,
// the end of the gradient all-reduce) happens between runs.
void CompiledStep::run_split() {
  Device& dev = graph_->device();
  World& world = World::get();
  float* gradients = sync_.buckets.empty() ? nullptr : gradient_host_pointer();
  in_flight_ = true;
  for (size_t k = 0; k < segments_.size();) {
    if (host_work_before(k)) do_host_work_before(k);
    size_t end = k + 1;
    while (end < segments_.size() && !host_work_before(end)) ++end;
    for (size_t i = k; i < end; ++i) dev.submit(segments_[i].cmd, segments_[i].fence, "a part of the recorded step");
    for (size_t i = k; i < end; ++i) {
      while (!dev.wait(segments_[i].fence, 200'000, "a part of the recorded step")) world.progress();
      for (size_t b : segments_[i].buckets)
        world.start_sum(gradients + sync_.buckets[b].first_float, sync_.buckets[b].floats);
      world.progress();
    }
    k = end;
  }
  in_flight_ = false;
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
  if (segments_.size() == 1)
    g.device().submit_and_wait(segments_[0].cmd, "the recorded step");
  else
    run_split();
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
  std::vector<uint64_t> ticks(nodes.size() + segments_.size());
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
    const uint32_t q = query_of_node(i);  // q - 1: the node before in its segment, or the segment's start
    t.total_ms += double(ticks[q] - ticks[q - 1]) * ns_per_tick * 1e-6;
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
