#pragma once
// Vulkan's own graphics pipeline (vertex + fragment shaders, fixed-function rasterizer and depth test) drawing a
// mesh with the compute renderer's camera model and shading. It is the renderer's second reference in the tests
// and its yardstick in `vkpose bench render`; nothing else uses it. Colour (vertex colours or the default; no
// texture), camera z and model-frame xyz land in float attachments (an array layer and a render pass per item), and
// are copied to a host-visible buffer by every draw(), so its outputs end where the compute renderer's do: in buffers.
#include <vulkan/vulkan.h>

#include <memory>
#include <vector>

#include "render/mesh.h"
#include "render/renderer.h"

namespace vkp {

class Device;
class GraphicsBuffer;

class GraphicsRaster {
 public:
  GraphicsRaster(std::shared_ptr<Device> device, const Mesh& mesh, int width, int height, int batch,
                 const RenderSettings& settings = {});
  ~GraphicsRaster();
  GraphicsRaster(const GraphicsRaster&) = delete;
  GraphicsRaster& operator=(const GraphicsRaster&) = delete;

  // Draws items (their mesh ids are ignored: one mesh) with one recorded command buffer and waits.
  void draw(const std::vector<RenderItem>& items);
  // Item n of the last draw, in the compute renderer's layout (rgb and xyz planar; no normals or instances).
  RenderedImage image(int item) const;

 private:
  void create_targets();
  void create_pipeline(const Mesh& mesh);
  void record();

  std::shared_ptr<Device> device_;
  RenderSettings settings_;
  int width_, height_, batch_;
  uint32_t index_count_ = 0;
  bool has_normals_ = false, has_colors_ = false;
  std::unique_ptr<GraphicsBuffer> vertices_, indices_, items_, readback_;
  struct Target {
    VkImage image = VK_NULL_HANDLE;
    VkDeviceMemory memory = VK_NULL_HANDLE;
    std::vector<VkImageView> views;  // one per layer
    VkFormat format = VK_FORMAT_UNDEFINED;
    uint32_t texel_bytes = 0;
  };
  std::vector<Target> targets_;  // rgb, depth (camera z), xyz, then the depth-test attachment
  VkRenderPass render_pass_ = VK_NULL_HANDLE;
  std::vector<VkFramebuffer> framebuffers_;  // one per item
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkDescriptorPool pool_ = VK_NULL_HANDLE;
  VkDescriptorSet set_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
};

}  // namespace vkp
