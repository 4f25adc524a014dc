#include "runtime/memory.h"

#include <algorithm>
#include <cstring>

#include "runtime/device.h"
#include "runtime/error.h"

namespace vkp {

uint64_t storage_alignment(const Device& device) {
  const DeviceProfile& p = device.profile();
  return std::max<uint64_t>({16, p.min_storage_buffer_offset_alignment, p.min_texel_buffer_offset_alignment});
}

void check_binding_range(const Device& device, uint64_t bytes, const std::string& tensor_name) {
  uint64_t limit = device.profile().max_storage_buffer_range;
  if (bytes > limit)
    fail("tensor '{}' needs {:.1f} MiB in one binding, more than the device's maxStorageBufferRange of {} MiB "
         "on '{}'; split it or use a smaller batch",
         tensor_name, bytes / 1048576.0, limit >> 20, device.profile().name);
}

DeviceBuffer::DeviceBuffer(Device& device, uint64_t bytes, std::string name, bool staging)
    : device_(device), size_(std::max<uint64_t>(bytes, 16)), name_(std::move(name)) {
  const auto& profile = device.profile();
  if (profile.max_allocation_size && size_ > profile.max_allocation_size)
    fail("'{}' needs {:.1f} MiB, more than the device's maxMemoryAllocationSize ({} MiB)", name_,
         size_ / 1048576.0, profile.max_allocation_size >> 20);
  device.reserve_memory(size_, name_);

  VkBufferCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  info.size = size_;
  info.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  if (profile.texel_operands) info.usage |= VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT;
  info.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  if (VkResult r = vkCreateBuffer(device.handle(), &info, nullptr, &buffer_); r != VK_SUCCESS) {
    device.release_memory(size_);
    fail("creating the {:.1f} MiB buffer '{}' on '{}' failed: {}", size_ / 1048576.0, name_, profile.name,
         vk_result_name(r));
  }
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(device.handle(), buffer_, &req);
  VkMemoryAllocateInfo alloc{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  alloc.allocationSize = req.size;
  alloc.memoryTypeIndex = device.memory_type(staging);
  VkResult result = vkAllocateMemory(device.handle(), &alloc, nullptr, &memory_);
  if (result != VK_SUCCESS) {
    vkDestroyBuffer(device.handle(), buffer_, nullptr);
    device.release_memory(size_);
    fail("allocating {:.1f} MiB for '{}' on '{}' failed: {}", size_ / 1048576.0, name_, profile.name,
         vk_result_name(result));
  }
  check_vk(vkBindBufferMemory(device.handle(), buffer_, memory_, 0), "vkBindBufferMemory");
  VkPhysicalDeviceMemoryProperties props;
  vkGetPhysicalDeviceMemoryProperties(device.physical(), &props);
  if (props.memoryTypes[alloc.memoryTypeIndex].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) {
    check_vk(vkMapMemory(device.handle(), memory_, 0, VK_WHOLE_SIZE, 0, &mapped_), "vkMapMemory");
    direct_ = staging || !device.force_staging();
  }
}

DeviceBuffer::~DeviceBuffer() {
  for (auto& [range, view] : views_) vkDestroyBufferView(device_.handle(), view, nullptr);
  if (mapped_) vkUnmapMemory(device_.handle(), memory_);
  vkDestroyBuffer(device_.handle(), buffer_, nullptr);
  vkFreeMemory(device_.handle(), memory_, nullptr);
  device_.release_memory(size_);
}

VkBufferView DeviceBuffer::texel_view(uint64_t offset, uint64_t bytes, uint32_t floats, const std::string& tensor) {
  const DeviceProfile& p = device_.profile();
  if (!p.texel_operands) fail("tensor '{}': '{}' has no R32F / RGBA32F uniform texel buffers", tensor, p.name);
  if (floats != 1 && floats != 4) fail("tensor '{}': texels of {} floats (1 or 4 are offered)", tensor, floats);
  const uint64_t texel = 4ull * floats;
  if (bytes % texel || offset % std::max<uint64_t>(16, p.min_texel_buffer_offset_alignment))
    fail("tensor '{}' ({} bytes at offset {}) cannot be read as {}-byte texels: its size must be a multiple of the "
         "texel and its offset of the device's texel offset alignment ({} bytes)",
         tensor, bytes, offset, texel, p.min_texel_buffer_offset_alignment);
  if (bytes / texel > p.max_texel_buffer_elements)
    fail("tensor '{}' needs {} texels, more than the device's maxTexelBufferElements ({})", tensor, bytes / texel,
         p.max_texel_buffer_elements);
  std::lock_guard lock(views_mutex_);
  auto it = views_.find({offset, bytes, floats});
  if (it != views_.end()) return it->second;
  VkBufferViewCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
  info.buffer = buffer_;
  info.format = floats == 1 ? VK_FORMAT_R32_SFLOAT : VK_FORMAT_R32G32B32A32_SFLOAT;
  info.offset = offset;
  info.range = bytes;
  VkBufferView view;
  check_vk(vkCreateBufferView(device_.handle(), &info, nullptr, &view), "vkCreateBufferView");
  views_.emplace(std::make_tuple(offset, bytes, floats), view);
  return view;
}

void DeviceBuffer::write(uint64_t offset, const void* src, uint64_t bytes) {
  if (offset + bytes > size_) fail("write of {} bytes at {} overruns buffer '{}' ({} bytes)", bytes, offset, name_, size_);
  if (bytes == 0) return;
  if (direct_) {
    std::memcpy(static_cast<char*>(mapped_) + offset, src, bytes);
    return;
  }
  DeviceBuffer staging(device_, bytes, name_ + " (upload staging)", true);
  staging.write(0, src, bytes);
  device_.run_once([&](VkCommandBuffer cmd) {
    VkBufferCopy copy{0, offset, bytes};
    vkCmdCopyBuffer(cmd, staging.handle(), buffer_, 1, &copy);
  });
}

void DeviceBuffer::read(uint64_t offset, void* dst, uint64_t bytes) const {
  if (offset + bytes > size_) fail("read of {} bytes at {} overruns buffer '{}' ({} bytes)", bytes, offset, name_, size_);
  if (bytes == 0) return;
  if (direct_) {
    std::memcpy(dst, static_cast<const char*>(mapped_) + offset, bytes);
    return;
  }
  DeviceBuffer staging(device_, bytes, name_ + " (download staging)", true);
  device_.run_once([&](VkCommandBuffer cmd) {
    VkBufferCopy copy{offset, 0, bytes};
    vkCmdCopyBuffer(cmd, buffer_, staging.handle(), 1, &copy);
  });
  staging.read(0, dst, bytes);
}

void DeviceBuffer::fill_zero() {
  if (direct_) {
    std::memset(mapped_, 0, size_);
    return;
  }
  device_.run_once([&](VkCommandBuffer cmd) { vkCmdFillBuffer(cmd, buffer_, 0, VK_WHOLE_SIZE, 0); });
}

Arena::Arena(Device& device, std::string name, uint64_t chunk_bytes)
    : device_(device), name_(std::move(name)), chunk_bytes_(chunk_bytes) {}

Slice Arena::allocate(uint64_t bytes, const std::string& tensor_name) {
  check_binding_range(device_, bytes, tensor_name);
  uint64_t align = storage_alignment(device_);
  uint64_t padded = align_up(std::max<uint64_t>(bytes, 4), align);
  if (chunks_.empty() || used_in_last_ + padded > chunks_.back()->size()) {
    uint64_t size = std::max(chunk_bytes_, padded);
    try {
      chunks_.push_back(std::make_unique<DeviceBuffer>(device_, size, fmt::format("{} chunk {}", name_, chunks_.size())));
    } catch (const Error& e) {
      fail("tensor '{}' ({:.1f} MiB) does not fit: {}", tensor_name, bytes / 1048576.0, e.what());
    }
    chunks_.back()->fill_zero();
    used_in_last_ = 0;
  }
  Slice s{chunks_.back().get(), used_in_last_, bytes};
  used_in_last_ += padded;
  return s;
}

uint64_t Arena::bytes_reserved() const {
  uint64_t total = 0;
  for (const auto& c : chunks_) total += c->size();
  return total;
}

}  // namespace vkp
