#include "runtime/gradient_sync.h"

#include <algorithm>
#include <cstring>

#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/recorder.h"

namespace vkp {

namespace {

bool writes(Access a) { return a == Access::Write || a == Access::ReadWrite; }

}  // namespace

GradientSyncPlan plan_gradient_sync(const Graph& graph, uint64_t bucket_bytes) {
  GradientSyncPlan plan;
  if (graph.gradients_complete_at() < 0) return plan;
  plan.sync_node = size_t(graph.gradients_complete_at());
  const ParameterStore& store = graph.parameters();
  const auto& entries = store.entries();
  const VkBuffer grads = store.grads().handle();

  // The last node writing into each parameter's gradient (entries are in increasing offset order).
  std::vector<int64_t> last_write(entries.size(), -1);
  const auto& nodes = graph.nodes();
  for (size_t i = 0; i < nodes.size(); ++i)
    for (const Binding& b : nodes[i].bindings) {
      if (!writes(b.access)) continue;
      ResolvedBinding r = resolve_binding(graph, b);
      if (r.buffer != grads) continue;
      if (i >= plan.sync_node)
        fail("{}: node {} writes parameter gradients ('{}') after the optimizer began; the gradient all-reduce "
             "would miss it",
             nodes[i].op, i, graph.info(b.tensor).name);
      const uint64_t begin = r.offset / 4, end = (r.offset + r.range + 3) / 4;
      auto first = std::upper_bound(entries.begin(), entries.end(), begin,
                                    [](uint64_t v, const ParameterStore::Entry& e) { return v < e.offset; });
      if (first != entries.begin()) --first;
      for (auto e = first; e != entries.end() && e->offset < end; ++e)
        if (e->offset + uint64_t(e->numel) > begin) last_write[size_t(e - entries.begin())] = int64_t(i);
    }

  // Buckets in reverse declaration order, each one contiguous range of the gradient buffer. A parameter without a
  // gradient between two with one (BatchNorm's running statistics, between its weight and bias and the next layer's)
  // stays inside the range: nothing reads its gradient bytes, and a bucket per gap would cut a ResNet's gradients
  // into a hundred small all-reduces.
  const uint64_t bucket_floats = std::max<uint64_t>(1, bucket_bytes / 4);
  GradientBucket open;
  auto close = [&] {
    if (open.parameters.empty()) return;
    plan.buckets.push_back(open);
    open = {};
  };
  for (size_t k = entries.size(); k-- > 0;) {
    if (last_write[k] < 0) continue;
    const auto& e = entries[k];
    if (open.parameters.empty()) {
      open.first_float = e.offset;
      open.floats = uint64_t(e.numel);
    } else {
      open.floats = open.first_float + open.floats - e.offset;
      open.first_float = e.offset;
    }
    open.ready_after = std::max(open.ready_after, size_t(last_write[k]));
    open.parameters.push_back(int(k));
    if (open.floats >= bucket_floats) close();
  }
  close();
  std::stable_sort(plan.buckets.begin(), plan.buckets.end(),
                   [](const GradientBucket& a, const GradientBucket& b) { return a.ready_after < b.ready_after; });
  return plan;
}

void check_parameters_in_sync(const ParameterStore& store, const std::string& when) {
  World& world = World::get();
  if (!world.distributed()) return;
  std::vector<uint64_t> hashes;
  for (size_t i = 0; i < store.entries().size(); ++i) {
    uint64_t h = 1469598103934665603ull;  // FNV-1a over the value bytes
    for (float v : store.read_values(int(i))) {
      uint32_t bits = 0;
      std::memcpy(&bits, &v, 4);
      for (int k = 0; k < 4; ++k) h = (h ^ ((bits >> (8 * k)) & 0xff)) * 1099511628211ull;
    }
    hashes.push_back(h);
  }
  const int64_t first = world.first_difference(hashes, "comparing the parameters " + when);
  if (first >= 0)
    fail("{}: the ranks' parameters differ {}, first in '{}' (--check-sync)", world.label(), when,
         store.entry(int(first)).name);
}

}  // namespace vkp
