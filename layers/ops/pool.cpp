#include "layers/ops/pool.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"

namespace vkp {

using namespace ops;

namespace {

// Must match the push block in shaders/pool/window.glsl.
struct WindowPush {
  uint32_t planes, in_h, in_w, out_h, out_w;
  uint32_t kernel_h, kernel_w, stride_h, stride_w, pad_h, pad_w, dilation_h, dilation_w;
};
struct PlanePush {
  uint32_t planes, in_h, in_w, out_h, out_w;
};

std::string pair_str(Pair2d p) { return std::to_string(p.h) + "x" + std::to_string(p.w); }

void require_nchw(const char* op, const Tensor& x) {
  if (!x.valid()) fail("{}: the input is not a valid tensor", op);
  require_f32(op, x);
  if (x.rank() != 4) fail("{}: input '{}' must be [N, C, H, W], has shape {}", op, x.name(), shape_str(x.shape()));
}

// The kernels index with 32-bit words.
void require_u32_count(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > std::numeric_limits<uint32_t>::max())
    fail("{}: '{}' of shape {} has more elements than 32-bit indexing allows", op, t.name(), shape_str(t.shape()));
}

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// PyTorch's pooling_output_shape: with ceil_mode the last window may run past the input, but must start inside
// it or its left padding.
int64_t pooled_size(int64_t in, int64_t kernel, int64_t stride, int64_t pad, int64_t dilation, bool ceil_mode) {
  int64_t out = floor_div(in + 2 * pad - dilation * (kernel - 1) - 1 + (ceil_mode ? stride - 1 : 0), stride) + 1;
  if (ceil_mode && (out - 1) * stride >= in + pad) --out;
  return out;
}

WindowPush window_push(const char* op, const Tensor& x, Pair2d kernel, Pair2d stride, Pair2d pad, Pair2d dilation,
                       bool ceil_mode) {
  require_nchw(op, x);
  const Shape s = x.shape();
  auto where = [&] {
    std::string w = fmt::format("input '{}' of shape {}, kernel {}, stride {}, padding {}", x.name(), shape_str(s),
                                pair_str(kernel), pair_str(stride), pair_str(pad));
    return dilation.h == 1 && dilation.w == 1 ? w : w + ", dilation " + pair_str(dilation);
  };
  if (kernel.h < 1 || kernel.w < 1 || stride.h < 1 || stride.w < 1 || dilation.h < 1 || dilation.w < 1 || pad.h < 0 ||
      pad.w < 0)
    fail("{}: kernel, stride and dilation must be positive and padding non-negative ({})", op, where());
  if (2 * pad.h > kernel.h || 2 * pad.w > kernel.w)
    fail("{}: padding must be at most half the kernel ({})", op, where());
  int64_t out_h = pooled_size(s[2], kernel.h, stride.h, pad.h, dilation.h, ceil_mode);
  int64_t out_w = pooled_size(s[3], kernel.w, stride.w, pad.w, dilation.w, ceil_mode);
  if (out_h < 1 || out_w < 1) fail("{}: the output would be {}x{} ({})", op, out_h, out_w, where());
  require_u32_count(op, x);
  return {.planes = uint32_t(s[0] * s[1]),
          .in_h = uint32_t(s[2]),
          .in_w = uint32_t(s[3]),
          .out_h = uint32_t(out_h),
          .out_w = uint32_t(out_w),
          .kernel_h = uint32_t(kernel.h),
          .kernel_w = uint32_t(kernel.w),
          .stride_h = uint32_t(stride.h),
          .stride_w = uint32_t(stride.w),
          .pad_h = uint32_t(pad.h),
          .pad_w = uint32_t(pad.w),
          .dilation_h = uint32_t(dilation.h),
          .dilation_w = uint32_t(dilation.w)};
}

Shape pooled_shape(const Tensor& x, uint32_t out_h, uint32_t out_w) {
  return {x.dim(0), x.dim(1), int64_t(out_h), int64_t(out_w)};
}

// One axis of a bilinear resize, computed on the host in float exactly as PyTorch's upsample kernels do
// (area_pixel_compute_scale, compute_source_index_and_lambda), so that the forward and the backward read the
// same taps. Output o reads inputs lo[o] and hi[o] with weights 1 - frac[o] and frac[o]; input i is read by the
// outputs [first[i], end[i]).
struct ResizeAxis {
  std::vector<int32_t> lo, hi, first, end;
  std::vector<float> frac;
};

ResizeAxis resize_axis(int64_t in, int64_t out, bool align_corners) {
  ResizeAxis a;
  float scale = align_corners ? (out > 1 ? float(in - 1) / float(out - 1) : 0.0f) : float(in) / float(out);
  for (int64_t o = 0; o < out; ++o) {
    int64_t i0 = o;
    float frac = 0.0f;
    if (in != out) {
      float src = align_corners ? scale * float(o) : std::max(scale * (float(o) + 0.5f) - 0.5f, 0.0f);
      i0 = std::min(int64_t(std::floor(src)), in - 1);
      frac = std::clamp(src - float(i0), 0.0f, 1.0f);
    }
    a.lo.push_back(int32_t(i0));
    a.hi.push_back(int32_t(in != out && i0 < in - 1 ? i0 + 1 : i0));
    a.frac.push_back(frac);
  }
  a.first.assign(size_t(in), 0);
  a.end.assign(size_t(in), 0);
  for (int64_t o = out; o-- > 0;)
    for (int32_t i : {a.lo[size_t(o)], a.hi[size_t(o)]}) {
      if (a.end[size_t(i)] == 0) a.end[size_t(i)] = int32_t(o + 1);
      a.first[size_t(i)] = int32_t(o);
    }
  return a;
}

template <typename T>
void append(std::vector<T>& to, const std::vector<T>& from) {
  to.insert(to.end(), from.begin(), from.end());
}

}  // namespace

Tensor max_pool2d(Tensor x, Pair2d kernel, Pair2d stride, Pair2d padding, Pair2d dilation, bool ceil_mode) {
  const char* op = "max_pool2d";
  Graph& g = graph_of(op, {x});
  WindowPush p = window_push(op, x, kernel, stride, padding, dilation, ceil_mode);
  Shape shape = pooled_shape(x, p.out_h, p.out_w);
  Tensor y = g.temporary(op, shape);
  require_u32_count(op, y);
  Tensor argmax = g.temporary("max_pool2d.argmax", shape, DType::I32);
  Node n = make_node(op, "pool/max_pool", {in(x), out(y), out(argmax)}, grid_1d(y.numel(), 256));
  n.set_push(p);
  g.dispatch(std::move(n));
  Shape x_shape = x.shape();
  g.record(op, {x}, {y}, [argmax, x_shape, p](const GradList& gy) -> GradList {
    Graph& g = argmax.graph();
    Tensor gx = g.temporary("max_pool2d_backward", x_shape);
    Node n = make_node("max_pool2d_backward", "pool/max_pool_backward", {in(gy[0]), in(argmax), out(gx)},
                       grid_1d(gx.numel(), 256));
    n.set_push(p);
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

Tensor avg_pool2d(Tensor x, Pair2d kernel, Pair2d stride, Pair2d padding, bool count_include_pad, bool ceil_mode) {
  const char* op = "avg_pool2d";
  Graph& g = graph_of(op, {x});
  WindowPush p = window_push(op, x, kernel, stride, padding, 1, ceil_mode);
  Tensor y = g.temporary(op, pooled_shape(x, p.out_h, p.out_w));
  require_u32_count(op, y);
  Node n = make_node(op, "pool/avg_pool", {in(x), out(y)}, grid_1d(y.numel(), 256), {uint32_t(count_include_pad)});
  n.set_push(p);
  g.dispatch(std::move(n));
  Shape x_shape = x.shape();
  g.record(op, {x}, {y}, [y, x_shape, p, count_include_pad](const GradList& gy) -> GradList {
    Graph& g = y.graph();
    Tensor gx = g.temporary("avg_pool2d_backward", x_shape);
    Node n = make_node("avg_pool2d_backward", "pool/avg_pool_backward", {in(gy[0]), out(gx)}, grid_1d(gx.numel(), 256),
                       {uint32_t(count_include_pad)});
    n.set_push(p);
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

// Output sizes given by the caller (adaptive pooling, resize) must be positive and indexable in 32 bits.
static void require_output_size(const char* op, const Tensor& x, int64_t out_h, int64_t out_w) {
  if (out_h < 1 || out_w < 1)
    fail("{}: output size {}x{} for input '{}' of shape {} must be positive", op, out_h, out_w, x.name(),
         shape_str(x.shape()));
  require_u32_count(op, x);
}

Tensor adaptive_avg_pool2d(Tensor x, int64_t out_h, int64_t out_w) {
  const char* op = "adaptive_avg_pool2d";
  Graph& g = graph_of(op, {x});
  require_nchw(op, x);
  require_output_size(op, x, out_h, out_w);
  const Shape s = x.shape();
  PlanePush p{uint32_t(s[0] * s[1]), uint32_t(s[2]), uint32_t(s[3]), uint32_t(out_h), uint32_t(out_w)};
  Tensor y = g.temporary(op, {s[0], s[1], out_h, out_w});
  require_u32_count(op, y);
  Node n = make_node(op, "pool/adaptive_avg_pool", {in(x), out(y)}, grid_1d(y.numel(), 256));
  n.set_push(p);
  g.dispatch(std::move(n));
  g.record(op, {x}, {y}, [y, s, p](const GradList& gy) -> GradList {
    Graph& g = y.graph();
    Tensor gx = g.temporary("adaptive_avg_pool2d_backward", s);
    Node n = make_node("adaptive_avg_pool2d_backward", "pool/adaptive_avg_pool_backward", {in(gy[0]), out(gx)},
                       grid_1d(gx.numel(), 256));
    n.set_push(p);
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

Tensor global_avg_pool(Tensor x, bool keepdim) {
  graph_of("global_avg_pool", {x});
  require_nchw("global_avg_pool", x);
  // H and W are adjacent: one row-sum dispatch, and reduce's backward is already the right broadcast.
  return mean(x, {2, 3}, keepdim);
}

Tensor resize_bilinear(Tensor x, int64_t out_h, int64_t out_w, bool align_corners) {
  const char* op = "resize_bilinear";
  Graph& g = graph_of(op, {x});
  require_nchw(op, x);
  require_output_size(op, x, out_h, out_w);
  const Shape s = x.shape();
  // Taps of both axes in one i32 table and their weights in one f32 table (layouts in resize_bilinear.comp).
  ResizeAxis rows = resize_axis(s[2], out_h, align_corners), cols = resize_axis(s[3], out_w, align_corners);
  std::vector<int32_t> taps;
  for (const auto* v : {&rows.lo, &rows.hi, &cols.lo, &cols.hi, &rows.first, &rows.end, &cols.first, &cols.end})
    append(taps, *v);
  std::vector<float> weights = rows.frac;
  append(weights, cols.frac);
  Tensor tap_table = g.constant_int("resize_bilinear.taps", {int64_t(taps.size())}, taps);
  Tensor weight_table = g.constant("resize_bilinear.weights", {int64_t(weights.size())}, weights);

  PlanePush p{uint32_t(s[0] * s[1]), uint32_t(s[2]), uint32_t(s[3]), uint32_t(out_h), uint32_t(out_w)};
  Tensor y = g.temporary(op, {s[0], s[1], out_h, out_w});
  require_u32_count(op, y);
  Node n =
      make_node(op, "pool/resize_bilinear", {in(x), in(tap_table), in(weight_table), out(y)}, grid_1d(y.numel(), 256));
  n.set_push(p);
  g.dispatch(std::move(n));
  g.record(op, {x}, {y}, [s, p, tap_table, weight_table](const GradList& gy) -> GradList {
    Graph& g = tap_table.graph();
    Tensor gx = g.temporary("resize_bilinear_backward", s);
    Node n = make_node("resize_bilinear_backward", "pool/resize_bilinear_backward",
                       {in(gy[0]), in(tap_table), in(weight_table), out(gx)}, grid_1d(gx.numel(), 256));
    n.set_push(p);
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

}  // namespace vkp
