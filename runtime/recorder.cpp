#include "runtime/recorder.h"

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/kernels.h"

namespace vkp {

ResolvedBinding resolve_binding(const Graph& graph, const Binding& binding) {
  Slice s = resolve_slice(graph, binding.tensor);
  const TensorInfo& t = graph.info(binding.tensor);
  if (!s.buffer) fail("tensor '{}' has no storage (is it used before being planned?)", t.name);
  check_binding_range(graph.device(), s.bytes, t.name);
  ResolvedBinding r{s.buffer->handle(), s.offset, align_up(s.bytes, 4), binding.access};
  if (binding.texel_floats) r.texel_view = s.buffer->texel_view(s.offset, s.bytes, binding.texel_floats, t.name);
  return r;
}

uint32_t texel_mask(const Node& node) {
  uint32_t mask = 0;
  for (size_t i = 0; i < node.bindings.size(); ++i)
    if (node.bindings[i].texel_floats) mask |= 1u << i;
  return mask;
}

VkDescriptorPool create_descriptor_pool(Device& device, uint32_t sets, uint32_t buffers_per_set) {
  // Any binding may be a storage buffer or a texel buffer.
  const uint32_t count = std::max(1u, sets * buffers_per_set);
  VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, count},
                                   {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, count}};
  VkDescriptorPoolCreateInfo info{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  info.maxSets = std::max(1u, sets);
  info.poolSizeCount = 2;
  info.pPoolSizes = sizes;
  VkDescriptorPool pool;
  check_vk(vkCreateDescriptorPool(device.handle(), &info, nullptr, &pool), "vkCreateDescriptorPool");
  return pool;
}

void record_dispatch(Device& device, VkCommandBuffer cmd, const Node& node,
                     const std::vector<ResolvedBinding>& bindings, VkDescriptorPool pool) {
  uint32_t n = uint32_t(bindings.size());
  const Pipeline& p = device.kernels().pipeline(node.kernel, node.spec, n, texel_mask(node));
  vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, p.pipeline);
  std::vector<VkDescriptorBufferInfo> infos(n);
  std::vector<VkWriteDescriptorSet> writes(n);
  VkDescriptorSet set = VK_NULL_HANDLE;
  if (!device.use_push_descriptors()) {
    VkDescriptorSetAllocateInfo alloc{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    alloc.descriptorPool = pool;
    alloc.descriptorSetCount = 1;
    alloc.pSetLayouts = &p.set_layout;
    check_vk(vkAllocateDescriptorSets(device.handle(), &alloc, &set), "vkAllocateDescriptorSets");
  }
  for (uint32_t i = 0; i < n; ++i) {
    infos[i] = {bindings[i].buffer, bindings[i].offset, bindings[i].range};
    writes[i] = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    writes[i].dstSet = set;
    writes[i].dstBinding = i;
    writes[i].descriptorCount = 1;
    if (bindings[i].texel_view) {
      writes[i].descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER;
      writes[i].pTexelBufferView = &bindings[i].texel_view;
    } else {
      writes[i].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
      writes[i].pBufferInfo = &infos[i];
    }
  }
  if (device.use_push_descriptors()) {
    device.push_descriptor_fn()(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, p.layout, 0, n, writes.data());
  } else {
    vkUpdateDescriptorSets(device.handle(), n, writes.data(), 0, nullptr);
    vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, p.layout, 0, 1, &set, 0, nullptr);
  }
  // Always push the full range the layout declares, zero-padded, so no push-constant byte is undefined.
  uint8_t push[kMaxPushConstantBytes] = {};
  std::copy(node.push.begin(), node.push.end(), push);
  vkCmdPushConstants(cmd, p.layout, VK_SHADER_STAGE_COMPUTE_BIT, 0, kMaxPushConstantBytes, push);
  vkCmdDispatch(cmd, node.groups[0], node.groups[1], node.groups[2]);
}

void full_barrier(VkCommandBuffer cmd) {
  VkMemoryBarrier barrier{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  barrier.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  barrier.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT;
  vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, 0, 1, &barrier, 0, nullptr, 0, nullptr);
}

void host_read_barrier(VkCommandBuffer cmd) {
  VkMemoryBarrier barrier{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  barrier.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT;
  barrier.dstAccessMask = VK_ACCESS_HOST_READ_BIT | VK_ACCESS_TRANSFER_READ_BIT;
  vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                       VK_PIPELINE_STAGE_HOST_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &barrier, 0, nullptr, 0,
                       nullptr);
}

bool HazardTracker::overlaps(const std::vector<Range>& ranges, const ResolvedBinding& b) {
  for (const Range& r : ranges)
    if (r.buffer == b.buffer && b.offset < r.end && r.begin < b.offset + b.range) return true;
  return false;
}

bool HazardTracker::conflicts(const std::vector<ResolvedBinding>& bindings) const {
  for (const auto& b : bindings) {
    if (overlaps(writes_, b)) return true;                            // read/write after write
    if (b.access != Access::Read && overlaps(reads_, b)) return true;  // write after read
  }
  return false;
}

void HazardTracker::add(const std::vector<ResolvedBinding>& bindings) {
  for (const auto& b : bindings) {
    Range r{b.buffer, b.offset, b.offset + b.range};
    if (b.access != Access::Write) reads_.push_back(r);
    if (b.access != Access::Read) writes_.push_back(r);
  }
}

void HazardTracker::clear() {
  reads_.clear();
  writes_.clear();
}

}  // namespace vkp
