#include "layers/ops/crop_resize.h"

#include <limits>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

// Must match the push block in shaders/crop_resize/crop_resize.glsl.
struct CropResizePush {
  uint32_t items, channels, in_h, in_w, out_h, out_w;
};

void require_u32_count(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > std::numeric_limits<uint32_t>::max())
    fail("{}: '{}' of shape {} has more elements than 32-bit indexing allows", op, t.name(), shape_str(t.shape()));
}

}  // namespace

Tensor crop_resize(Tensor image, Tensor crops, int64_t out_h, int64_t out_w) {
  const char* op = "crop_resize";
  Graph& g = graph_of(op, {image, crops});
  if (!image.valid() || !crops.valid()) fail("{}: the image and the crop windows must be valid tensors", op);
  require_f32(op, image);
  require_f32(op, crops);
  if (image.rank() != 4)
    fail("{}: image '{}' must be [N, C, H, W], has shape {}", op, image.name(), shape_str(image.shape()));
  const Shape s = image.shape();
  if (crops.shape() != Shape{s[0], 4})
    fail("{}: crop windows '{}' must be [{}, 4] (x0, y0, width, height per item of '{}'), have shape {}", op,
         crops.name(), s[0], image.name(), shape_str(crops.shape()));
  if (out_h < 1 || out_w < 1)
    fail("{}: output size {}x{} for image '{}' must be positive", op, out_h, out_w, image.name());
  require_u32_count(op, image);
  CropResizePush p{uint32_t(s[0]), uint32_t(s[1]), uint32_t(s[2]), uint32_t(s[3]), uint32_t(out_h), uint32_t(out_w)};
  Tensor y = g.temporary(op, {s[0], s[1], out_h, out_w});
  require_u32_count(op, y);
  Node n = make_node(op, "crop_resize/crop_resize", {in(image), in(crops), out(y)}, grid_1d(y.numel(), 256));
  n.set_push(p);
  g.dispatch(std::move(n));
  // Only the image is differentiable; the windows are data.
  g.record(op, {image}, {y}, [s, p, crops](const GradList& gy) -> GradList {
    Graph& g = crops.graph();
    Tensor gx = g.temporary("crop_resize_backward", s);
    Node n = make_node("crop_resize_backward", "crop_resize/crop_resize_backward", {in(gy[0]), in(crops), out(gx)},
                       grid_1d(gx.numel(), 256));
    n.set_push(p);
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

}  // namespace vkp
