#include "runtime/planner.h"

#include <algorithm>
#include <numeric>

#include "runtime/memory.h"

namespace vkp {

MemoryPlan plan_memory_offsets(const std::vector<LiveRange>& ranges, uint64_t alignment) {
  MemoryPlan plan;
  plan.offsets.assign(ranges.size(), 0);
  std::vector<size_t> order(ranges.size());
  std::iota(order.begin(), order.end(), 0);
  // Place in order of first use; among tensors born together, the largest first (less fragmentation).
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (ranges[a].first != ranges[b].first) return ranges[a].first < ranges[b].first;
    return ranges[a].bytes > ranges[b].bytes;
  });
  struct Live {
    uint64_t begin, end;
    size_t last;
  };
  std::vector<Live> live;  // sorted by begin
  for (size_t index : order) {
    const LiveRange& r = ranges[index];
    uint64_t size = align_up(std::max<uint64_t>(r.bytes, 4), alignment);
    plan.unplanned_bytes += size;
    live.erase(std::remove_if(live.begin(), live.end(), [&](const Live& l) { return l.last < r.first; }), live.end());
    // Best fit among the gaps between live blocks, else the end.
    uint64_t best = UINT64_MAX, best_gap = UINT64_MAX, cursor = 0;
    for (const Live& l : live) {
      if (l.begin >= cursor + size && l.begin - cursor < best_gap) best = cursor, best_gap = l.begin - cursor;
      cursor = std::max(cursor, l.end);
    }
    if (best == UINT64_MAX) best = cursor;
    plan.offsets[index] = best;
    plan.arena_bytes = std::max(plan.arena_bytes, best + size);
    Live entry{best, best + size, r.last};
    live.insert(std::upper_bound(live.begin(), live.end(), entry, [](const Live& a, const Live& b) { return a.begin < b.begin; }),
                entry);
  }
  return plan;
}

}  // namespace vkp
