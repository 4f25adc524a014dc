#pragma once
// Liveness-based placement of step temporaries in one arena: a tensor may reuse bytes whose previous
// owner's last reader ran before the new tensor's first writer.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace vkp {

struct LiveRange {
  int tensor = -1;
  uint64_t bytes = 0;
  size_t first = 0;  // index of the first node that touches the tensor
  size_t last = 0;   // index of the last node that touches it (node count for retained tensors)
};

struct MemoryPlan {
  std::vector<uint64_t> offsets;  // one per LiveRange, in order
  uint64_t arena_bytes = 0;
  uint64_t unplanned_bytes = 0;  // the sum of all sizes, what no reuse would take
};

MemoryPlan plan_memory_offsets(const std::vector<LiveRange>& ranges, uint64_t alignment);

}  // namespace vkp
