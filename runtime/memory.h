#pragma once
// Device memory: a few large buffers, suballocated. Tensors never own a VkDeviceMemory of their own.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

namespace vkp {

class Device;

// One VkBuffer bound to its own VkDeviceMemory, mapped when the memory is host-visible.
class DeviceBuffer {
 public:
  // `staging` buffers live in host-visible memory and serve copies to and from device-only memory.
  DeviceBuffer(Device& device, uint64_t bytes, std::string name, bool staging = false);
  ~DeviceBuffer();
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;

  void write(uint64_t offset, const void* src, uint64_t bytes);
  void read(uint64_t offset, void* dst, uint64_t bytes) const;
  void fill_zero();

  VkBuffer handle() const { return buffer_; }
  uint64_t size() const { return size_; }
  const std::string& name() const { return name_; }
  // Host pointer when writes can go straight to the device's memory; null when staging is needed.
  void* direct_pointer() const { return direct_ ? mapped_ : nullptr; }
  // A uniform texel buffer view of `bytes` at `offset` with `floats` (1: R32F, 4: RGBA32F) per texel; the size a
  // multiple of the texel, the offset of the device's texel offset alignment. Created once, kept until the buffer
  // is destroyed. `tensor` names the error.
  VkBufferView texel_view(uint64_t offset, uint64_t bytes, uint32_t floats, const std::string& tensor);

 private:
  Device& device_;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  void* mapped_ = nullptr;
  bool direct_ = false;
  uint64_t size_ = 0;
  std::string name_;
  std::mutex views_mutex_;
  std::map<std::tuple<uint64_t, uint64_t, uint32_t>, VkBufferView> views_;  // by (offset, bytes, floats)
};

// Where a tensor's bytes are: a range of one DeviceBuffer.
struct Slice {
  DeviceBuffer* buffer = nullptr;
  uint64_t offset = 0;
  uint64_t bytes = 0;
};

// A bump allocator over large DeviceBuffers (chunks); everything is freed with the arena.
class Arena {
 public:
  Arena(Device& device, std::string name, uint64_t chunk_bytes = 64ull << 20);
  Slice allocate(uint64_t bytes, const std::string& tensor_name);
  uint64_t bytes_reserved() const;

 private:
  Device& device_;
  std::string name_;
  uint64_t chunk_bytes_;
  uint64_t used_in_last_ = 0;
  std::vector<std::unique_ptr<DeviceBuffer>> chunks_;
};

// Bytes are padded to this alignment (minStorageBufferOffsetAlignment, at least 16) so any tensor can be bound.
uint64_t storage_alignment(const Device& device);
inline uint64_t align_up(uint64_t value, uint64_t alignment) { return (value + alignment - 1) / alignment * alignment; }
// Throws an Error naming the tensor when one binding of `bytes` exceeds maxStorageBufferRange.
void check_binding_range(const Device& device, uint64_t bytes, const std::string& tensor_name);

}  // namespace vkp
