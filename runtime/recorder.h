#pragma once
// Recording dispatches: descriptor binding (push descriptors or pre-allocated sets) and the hazard tracker
// that inserts a barrier only where a node touches bytes an earlier, unsynchronized node wrote (or reads
// bytes a later node overwrites).
#include <vulkan/vulkan.h>

#include <vector>

#include "runtime/graph.h"

namespace vkp {

struct ResolvedBinding {
  VkBuffer buffer = VK_NULL_HANDLE;
  uint64_t offset = 0;
  uint64_t range = 0;
  Access access = Access::Read;
  VkBufferView texel_view = VK_NULL_HANDLE;  // set for a binding read as texels
};

// Bit i set where binding i of `node` is read as texels (the pipeline layout's descriptor types).
uint32_t texel_mask(const Node& node);

ResolvedBinding resolve_binding(const Graph& graph, const Binding& binding);
VkDescriptorPool create_descriptor_pool(Device& device, uint32_t sets, uint32_t buffers_per_set);
// Binds pipeline and descriptors, pushes constants, dispatches. `pool` is used when push descriptors are off.
void record_dispatch(Device& device, VkCommandBuffer cmd, const Node& node,
                     const std::vector<ResolvedBinding>& bindings, VkDescriptorPool pool);
void full_barrier(VkCommandBuffer cmd);       // compute writes -> compute reads/writes
void host_read_barrier(VkCommandBuffer cmd);  // compute writes -> host reads

class HazardTracker {
 public:
  // True when `bindings` conflict with accesses since the last barrier; the caller then records one and
  // calls clear(). Read-after-read never conflicts.
  bool conflicts(const std::vector<ResolvedBinding>& bindings) const;
  void add(const std::vector<ResolvedBinding>& bindings);
  void clear();

 private:
  struct Range {
    VkBuffer buffer;
    uint64_t begin, end;
  };
  static bool overlaps(const std::vector<Range>& ranges, const ResolvedBinding& b);
  std::vector<Range> reads_, writes_;
};

}  // namespace vkp
