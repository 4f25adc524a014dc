#include "layers/ops/conv.h"

#include <algorithm>
#include <array>
#include <cstdlib>
#include <string>

#include "layers/ops/matmul.h"
#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

// Mirrors ConvShape in shaders/conv/conv_shape.glsl.
struct ConvPush {
  uint32_t n, c, h, w;
  uint32_t o, oh, ow;
  uint32_t kh, kw;
  uint32_t stride_h, stride_w;
  int32_t pad_h, pad_w;
  uint32_t dilation_h, dilation_w;
  uint32_t groups;
  uint32_t channel_tiles = 1;
  uint32_t chunk = 0;
  float alpha = 1.0f;
};

struct ConvGeometry {
  int64_t n = 0, c = 0, h = 0, w = 0;  // input
  int64_t o = 0, kh = 0, kw = 0;       // weight
  int64_t oh = 0, ow = 0;              // output
  Conv2dOptions opt;
  int64_t cg() const { return c / opt.groups; }
  int64_t og() const { return o / opt.groups; }
  int64_t cols() const { return cg() * kh * kw; }  // the GEMM reduction length of the forward

  ConvPush push(int64_t channel_tiles) const {
    ConvPush p{uint32_t(n),
               uint32_t(c),
               uint32_t(h),
               uint32_t(w),
               uint32_t(o),
               uint32_t(oh),
               uint32_t(ow),
               uint32_t(kh),
               uint32_t(kw),
               uint32_t(opt.stride_h),
               uint32_t(opt.stride_w),
               opt.pad_h,
               opt.pad_w,
               uint32_t(opt.dilation_h),
               uint32_t(opt.dilation_w),
               uint32_t(opt.groups)};
    p.channel_tiles = uint32_t(channel_tiles);
    return p;
  }
};

// Checks the operands of conv1d (spatial = 1: x [N, C, L], weight [O, C/g, K]; `opt` carries the width axis)
// or conv2d (spatial = 2), naming the op, the tensors and their shapes.
ConvGeometry conv_geometry(const char* op, int spatial, const Tensor& x, const Tensor& weight, const Tensor& bias,
                           const Conv2dOptions& opt) {
  graph_of(op, {x, weight, bias});
  if (!x.valid() || !weight.valid()) fail("{}: the input and the weight must be valid tensors", op);
  require_f32(op, x);
  require_f32(op, weight);
  if (bias.valid()) require_f32(op, bias);
  const char* x_layout = spatial == 1 ? "[N, C, L]" : "[N, C, H, W]";
  const char* w_layout = spatial == 1 ? "[O, C/groups, K]" : "[O, C/groups, KH, KW]";
  if (x.rank() != 2 + spatial)
    fail("{}: input '{}' must be {}, has shape {}", op, x.name(), x_layout, shape_str(x.shape()));
  if (weight.rank() != 2 + spatial)
    fail("{}: weight '{}' must be {}, has shape {}", op, weight.name(), w_layout, shape_str(weight.shape()));
  // "3" for conv1d, "3x3" for conv2d: values along the spatial axes.
  auto axes = [spatial](int64_t h, int64_t w) {
    return spatial == 1 ? fmt::format("{}", w) : fmt::format("{}x{}", h, w);
  };
  if (opt.stride_h < 1 || opt.stride_w < 1)
    fail("{}: stride must be at least 1, is {}", op, axes(opt.stride_h, opt.stride_w));
  if (opt.dilation_h < 1 || opt.dilation_w < 1)
    fail("{}: dilation must be at least 1, is {}", op, axes(opt.dilation_h, opt.dilation_w));
  if (opt.pad_h < 0 || opt.pad_w < 0) fail("{}: padding must not be negative, is {}", op, axes(opt.pad_h, opt.pad_w));
  if (opt.groups < 1) fail("{}: groups must be at least 1, is {}", op, opt.groups);

  Shape xs = x.shape(), ws = weight.shape();
  if (spatial == 1) {  // the 2-D view: a height of 1
    xs.insert(xs.begin() + 2, 1);
    ws.insert(ws.begin() + 2, 1);
  }
  ConvGeometry g;
  g.n = xs[0], g.c = xs[1], g.h = xs[2], g.w = xs[3];
  g.o = ws[0], g.kh = ws[2], g.kw = ws[3];
  g.opt = opt;
  if (g.o % opt.groups != 0)
    fail("{}: weight '{}' {} has {} output channels, which groups {} does not divide", op, weight.name(),
         shape_str(weight.shape()), g.o, opt.groups);
  if (ws[1] * opt.groups != g.c)
    fail("{}: input '{}' {} has {} channels, weight '{}' {} expects {} (groups {})", op, x.name(), shape_str(x.shape()),
         g.c, weight.name(), shape_str(weight.shape()), ws[1] * opt.groups, opt.groups);
  if (bias.valid() && bias.shape() != Shape{g.o})
    fail("{}: bias '{}' {} must be [{}] for weight '{}' {}", op, bias.name(), shape_str(bias.shape()), g.o,
         weight.name(), shape_str(weight.shape()));
  g.oh = (g.h + 2 * opt.pad_h - opt.dilation_h * (g.kh - 1) - 1) / opt.stride_h + 1;
  g.ow = (g.w + 2 * opt.pad_w - opt.dilation_w * (g.kw - 1) - 1) / opt.stride_w + 1;
  if (g.h + 2 * opt.pad_h < opt.dilation_h * (g.kh - 1) + 1 || g.w + 2 * opt.pad_w < opt.dilation_w * (g.kw - 1) + 1)
    fail("{}: input '{}' {} is too small for kernel {} (dilation {}, padding {})", op, x.name(), shape_str(x.shape()),
         axes(g.kh, g.kw), axes(opt.dilation_h, opt.dilation_w), axes(opt.pad_h, opt.pad_w));
  if (numel(xs) > UINT32_MAX || g.n * g.o * g.oh * g.ow > UINT32_MAX)
    fail("{}: input '{}' {} is too large for 32-bit indexing", op, x.name(), shape_str(x.shape()));
  return g;
}

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// Workgroups along x, folded into z beyond the 65535 limit (shaders index gl_WorkGroupID.x + z * x count).
std::array<uint32_t, 3> fold_grid(const char* op, int64_t blocks, int64_t y) {
  int64_t z = ceil_div(blocks, 65535);
  if (y > 65535 || z > 65535) fail("{}: a grid of {} x {} workgroups exceeds the device limit", op, blocks, y);
  return {uint32_t(ceil_div(blocks, z)), uint32_t(y), uint32_t(z)};
}

// The smallest power of two >= n, but at most the largest power of two <= cap: register tiles no wider than the
// channels they cover.
uint32_t pow2_tile(int64_t n, int64_t cap) {
  uint32_t t = 1;
  while (2 * int64_t(t) <= cap && int64_t(t) < n) t *= 2;
  return t;
}

// Rows per lane of the CPU kernels: up to 8 (the accumulator budget), evenly splitting `rows`.
uint32_t rows_per_lane(int64_t rows) { return uint32_t(ceil_div(rows, ceil_div(rows, 8))); }

// Workgroups the split-K weight gradient aims for: enough to keep every core (CPU) or SM (GPU) busy, while a
// GPU chunk keeps at least kGpuMinChunk output positions to amortize its tile loads.
constexpr int64_t kCpuWorkgroups = 32;
constexpr int64_t kGpuWorkgroups = 256;
constexpr int64_t kGpuMinChunk = 256;
// GPU-profile tile of the shared-memory implicit GEMM (shaders/conv/tiled_gemm.glsl).
constexpr int64_t kGemmTile = 64;
// CPU-profile kernels run 64 lanes per workgroup: a multiple of every power-of-two subgroup size up to 64.
constexpr int64_t kLanes = 64;

// The CPU kernels' last specialization constant: the device's subgroup size, which is gl_SubgroupSize for
// pipelines from SPIR-V 1.5 without a varying subgroup size (Vulkan spec, SubgroupSize built-in).
uint32_t subgroup_size(const Graph& g, const std::string& op) {
  uint32_t sg = g.device().profile().subgroup_size;
  if (sg == 0 || sg > uint32_t(kLanes) || (sg & (sg - 1)) != 0)
    fail("{}: the CPU kernels need a power-of-two subgroup size up to {}, the device reports {}", op, kLanes, sg);
  return sg;
}

// y = act(conv(x, weight) + bias): one dispatch.
Tensor conv_forward(const std::string& op, Tensor x, Tensor weight, Tensor bias, const ConvGeometry& geo,
                    Activation act) {
  Graph& g = x.graph();
  Tensor y = g.temporary(op, {geo.n, geo.o, geo.oh, geo.ow});
  // Without a bias the bias slot binds the weight again; HAS_BIAS = false keeps the kernel from reading it.
  std::vector<Binding> b = {in(x), in(weight), in(bias.valid() ? bias : weight), out(y)};
  Node n;
  int64_t tiles;
  if (gpu_profile(g)) {
    tiles = ceil_div(geo.og(), kGemmTile);
    n = make_node(op, "conv/forward_tiled", std::move(b),
                  fold_grid(op.c_str(), ceil_div(geo.n * geo.oh * geo.ow, kGemmTile), tiles * geo.opt.groups),
                  {uint32_t(bias.valid()), uint32_t(act)});
  } else {
    // Each (c, kw) step loads KH * OT / subgroup weights and the input window once: wide channel tiles pay off
    // most where KH is small.
    uint32_t ot = pow2_tile(geo.og(), geo.kh == 1 ? 64 : 32);
    uint32_t pt = rows_per_lane(geo.oh);
    tiles = ceil_div(geo.og(), ot);
    int64_t columns = geo.n * ceil_div(geo.oh, pt) * geo.ow;
    n = make_node(op, "conv/forward", std::move(b),
                  fold_grid(op.c_str(), ceil_div(columns, kLanes), tiles * geo.opt.groups),
                  {ot, pt, uint32_t(geo.kh), uint32_t(geo.opt.stride_h), uint32_t(geo.opt.dilation_h),
                   uint32_t(bias.valid()), uint32_t(act), subgroup_size(g, op)});
    read_as_texels(g, n, {0, 1});
  }
  n.set_push(geo.push(tiles));
  g.dispatch(std::move(n));
  return y;
}

// dx from dz (the gradient at the pre-activation output).
Tensor conv_backward_data(const std::string& op, Tensor dz, Tensor weight, const ConvGeometry& geo) {
  Graph& g = dz.graph();
  std::string name = op + "_backward_data";
  bool unit_stride = geo.opt.stride_h == 1 && geo.opt.stride_w == 1;
  if (!gpu_profile(g) && unit_stride) {
    // With stride 1 the backward data pass is the forward convolution of dz with the flipped weight (O and C
    // swapped per group), padded by (K - 1) * dilation - pad: the forward kernel's input reuse applies as is.
    Tensor flipped = g.temporary(name + ".weight", {geo.c, geo.og(), geo.kh, geo.kw});
    Node f = make_node(name, "conv/flip_weight", {in(weight), out(flipped)}, grid_1d(weight.numel(), 64));
    f.set_push(geo.push(1));
    g.dispatch(std::move(f));
    ConvGeometry t = geo;
    t.c = geo.o, t.h = geo.oh, t.w = geo.ow;
    t.o = geo.c, t.oh = geo.h, t.ow = geo.w;
    t.opt.pad_h = int(geo.opt.dilation_h * (geo.kh - 1)) - geo.opt.pad_h;
    t.opt.pad_w = int(geo.opt.dilation_w * (geo.kw - 1)) - geo.opt.pad_w;
    return conv_forward(name, dz, flipped, Tensor(), t, Activation::None);
  }
  Tensor dx = g.temporary(name, {geo.n, geo.c, geo.h, geo.w});
  std::vector<Binding> b = {in(dz), in(weight), out(dx)};
  Node n;
  int64_t tiles;
  if (gpu_profile(g)) {
    tiles = ceil_div(geo.cg(), kGemmTile);
    n = make_node(name, "conv/backward_data_tiled", std::move(b),
                  fold_grid(name.c_str(), ceil_div(geo.n * geo.h * geo.w, kGemmTile), tiles * geo.opt.groups));
  } else {
    // One phase (ih mod stride_h, iw mod stride_w) per workgroup along y; x covers the largest phase.
    uint32_t ct = pow2_tile(geo.cg(), 32), pt = rows_per_lane(ceil_div(geo.h, geo.opt.stride_h));
    tiles = ceil_div(geo.cg(), ct);
    int64_t phases = int64_t(geo.opt.stride_h) * geo.opt.stride_w;
    int64_t columns = geo.n * ceil_div(ceil_div(geo.h, geo.opt.stride_h), pt) * ceil_div(geo.w, geo.opt.stride_w);
    n = make_node(name, "conv/backward_data", std::move(b),
                  fold_grid(name.c_str(), ceil_div(columns, kLanes), phases * tiles * geo.opt.groups),
                  {ct, pt, subgroup_size(g, name)});
    read_as_texels(g, n, {0, 1});
  }
  n.set_push(geo.push(tiles));
  g.dispatch(std::move(n));
  return dx;
}

// dw from dz and the forward input: split over the reduction (output positions) into chunks whose partial
// sums one reduction adds, so that small weights still spread over every core.
Tensor conv_backward_weight(const std::string& op, Tensor dz, Tensor x, const ConvGeometry& geo) {
  Graph& g = dz.graph();
  std::string name = op + "_backward_weight";
  Shape wshape = {geo.o, geo.cg(), geo.kh, geo.kw};
  bool pointwise = geo.kh == 1 && geo.kw == 1 && geo.opt.stride_h == 1 && geo.opt.stride_w == 1 && geo.opt.pad_h == 0 &&
                   geo.opt.pad_w == 0;
  if (!gpu_profile(g) && pointwise && geo.og() > geo.cg()) {
    // A 1x1 weight gradient dw[o, c] = sum_p dz[o, p] x[c, p] is symmetric in (dz, o) and (x, c). The CPU kernel's
    // lanes own input channels, so with fewer of those than output channels it computes dw^T with the roles
    // swapped (dz as the input) and transposes that per group.
    ConvGeometry t = geo;
    t.c = geo.o, t.o = geo.c;
    Tensor dwt = conv_backward_weight(op, x, dz, t);  // [C, O / groups, 1, 1]
    return reshape(transpose(reshape(dwt, {geo.opt.groups, geo.cg(), geo.og()}), 1, 2), wshape);
  }
  int64_t tiles, blocks, items;  // channel tiles per group, workgroups along x, reduction items to chunk
  int64_t target_workgroups, max_chunks;
  std::string kernel;
  std::vector<uint32_t> spec;
  if (gpu_profile(g)) {
    kernel = "conv/backward_weight_tiled";
    tiles = ceil_div(geo.og(), kGemmTile);
    blocks = ceil_div(geo.cols(), kGemmTile);
    items = geo.n * geo.oh * geo.ow;
    target_workgroups = kGpuWorkgroups;
    max_chunks = ceil_div(items, kGpuMinChunk);
  } else {
    kernel = "conv/backward_weight";
    // Per step a lane loads PT * (new window rows) input values and OT / subgroup dy values for OT * PT * KH
    // FMAs. Measured: beyond ~160 accumulators spills cost more than the loads they save; within that, up to 3
    // pairs per lane (8 for 1x1) and the widest channel tile. PT stays within what the (c, kw) pairs need
    // (clamped pairs still load).
    int64_t pairs = geo.cg() * geo.kw;
    uint32_t pt = uint32_t(std::clamp<int64_t>(ceil_div(pairs, kLanes), 1, geo.kh == 1 ? 8 : 3));
    uint32_t ot = pow2_tile(geo.og(), std::clamp<int64_t>(160 / (pt * geo.kh), 1, 64));
    tiles = ceil_div(geo.og(), ot);
    blocks = ceil_div(pairs, kLanes * pt);
    items = geo.n * geo.ow;
    target_workgroups = kCpuWorkgroups;
    max_chunks = items;
    spec = {ot, pt, uint32_t(geo.kh), uint32_t(geo.opt.stride_h), uint32_t(geo.opt.dilation_h), subgroup_size(g, name)};
  }
  int64_t groups_xy = blocks * tiles * geo.opt.groups;
  int64_t chunks = std::clamp<int64_t>(ceil_div(target_workgroups, groups_xy), 1, max_chunks);
  int64_t chunk = ceil_div(items, chunks);
  chunks = ceil_div(items, chunk);
  if (blocks > 65535 || tiles * geo.opt.groups > 65535 || chunks > 65535)
    fail("{}: weight {} needs more workgroups than the device's grid limit", name, shape_str(wshape));
  Tensor partial = g.temporary(name, chunks == 1 ? wshape : Shape{chunks, numel(wshape)});
  Node n = make_node(name, kernel, {in(dz), in(x), out(partial)},
                     {uint32_t(blocks), uint32_t(tiles * geo.opt.groups), uint32_t(chunks)}, std::move(spec));
  read_as_texels(g, n, {0, 1});
  ConvPush push = geo.push(tiles);
  push.chunk = uint32_t(chunk);
  n.set_push(push);
  g.dispatch(std::move(n));
  return chunks == 1 ? partial : reshape(sum(partial, {0}), wshape);
}

Tensor conv_backward_bias(const std::string& op, Tensor dz, const ConvGeometry& geo) {
  Graph& g = dz.graph();
  std::string name = op + "_backward_bias";
  Tensor db = g.temporary(name, {geo.o});
  Node n = gpu_profile(g) ? make_node(name, "conv/bias_grad_subgroup", {in(dz), out(db)}, grid_1d(geo.o, 1))
                          : make_node(name, "conv/bias_grad", {in(dz), out(db)}, grid_1d(geo.o, 8));
  n.set_push(geo.push(1));
  g.dispatch(std::move(n));
  return db;
}

// A 1x1 convolution without padding or groups, which runs as GEMMs (VKPOSE_CONV1X1=direct keeps the direct
// convolution kernels instead, to compare the two in one build).
bool is_pointwise(const ConvGeometry& geo) {
  static const bool direct = [] {
    const char* v = std::getenv("VKPOSE_CONV1X1");
    return v && std::string(v) == "direct";
  }();
  return !direct && geo.kh == 1 && geo.kw == 1 && geo.opt.pad_h == 0 && geo.opt.pad_w == 0 && geo.opt.groups == 1;
}

// A 1x1 convolution is a GEMM per image, y[n] = W [O, C] x[n] [C, OH OW] + bias per row, once a strided one has
// subsampled x (two slices); its backward is GEMMs as well: dx[n] = W^T dz[n] and dw = sum_n dz[n] x[n]^T (one
// batched GEMM and a sum over the images). On Mesa 22's lavapipe this made ResNet50's training step 1.12x and its
// batch-1 forward 1.49x faster; Mesa 25's direct kernels beat its GEMM on these shapes (docs/throughput.md).
Tensor pointwise_conv(const std::string& op, Tensor x, Tensor weight, Tensor bias, const ConvGeometry& geo,
                      Activation fused, Tensor residual) {
  Graph& g = x.graph();
  if (geo.opt.stride_h > 1) x = slice(x, 2, 0, geo.h, geo.opt.stride_h);
  if (geo.opt.stride_w > 1) x = slice(x, 3, 0, geo.w, geo.opt.stride_w);
  const int64_t positions = geo.oh * geo.ow;
  Tensor xf = reshape(x, {geo.n, geo.c, positions});
  Tensor w = reshape(weight, {geo.o, geo.c});
  Tensor rf = residual.valid() ? reshape(residual, {geo.n, geo.o, positions}) : Tensor();
  Tensor y = gemm(op.c_str(), w, xf, bias, false, false, fused, BiasAlong::Rows, rf);  // [N, O, OH OW]
  g.record(op, {xf, w, bias, rf}, {y}, [op, xf, w, bias, rf, y, geo, fused](const GradList& gy) -> GradList {
    Tensor dz = fused == Activation::None ? gy[0] : activation_backward(gy[0], y, y, fused);
    Tensor dx, dw, db;
    if (xf.requires_grad()) dx = gemm((op + "_backward_data").c_str(), w, dz, Tensor(), true, false, Activation::None);
    if (w.requires_grad()) {
      std::string name = op + "_backward_weight";
      dw = geo.n == 1 ? gemm(name.c_str(), reshape(dz, {geo.o, dz.dim(-1)}), reshape(xf, {geo.c, xf.dim(-1)}), Tensor(),
                             false, true, Activation::None)
                      : sum(gemm(name.c_str(), dz, xf, Tensor(), false, true, Activation::None), {0});
    }
    if (bias.valid() && bias.requires_grad())
      db = conv_backward_bias(op, reshape(dz, {geo.n, geo.o, geo.oh, geo.ow}), geo);
    return {dx, dw, db, rf.valid() && rf.requires_grad() ? dz : Tensor()};
  });
  return reshape(y, {geo.n, geo.o, geo.oh, geo.ow});
}

// The forward node and its backward rule, over the 4-D views of conv2d and conv1d.
Tensor conv(const std::string& op, Tensor x, Tensor weight, Tensor bias, const ConvGeometry& geo, Activation act,
            Tensor residual) {
  // GELU's derivative needs its input, which the fused epilogue does not keep: it runs as its own op.
  Activation fused = act == Activation::GELU ? Activation::None : act;
  if (is_pointwise(geo)) {
    Tensor y = pointwise_conv(op, x, weight, bias, geo, fused, residual);
    return act == Activation::GELU ? gelu(y) : y;
  }
  // The direct kernels have no residual input: the sum and the activation run as elementwise ops after them.
  if (residual.valid()) return activate(add(conv(op, x, weight, bias, geo, Activation::None, Tensor()), residual), act);
  Tensor y = conv_forward(op, x, weight, bias, geo, fused);
  x.graph().record(op, {x, weight, bias}, {y}, [op, x, weight, bias, y, geo, fused](const GradList& gy) -> GradList {
    // Every fused activation's derivative follows from its output (relu and elu are positive exactly where
    // their input is), so y stands in for the pre-activation.
    Tensor dz = fused == Activation::None ? gy[0] : activation_backward(gy[0], y, y, fused);
    Tensor dx = x.requires_grad() ? conv_backward_data(op, dz, weight, geo) : Tensor();
    Tensor dw = weight.requires_grad() ? conv_backward_weight(op, dz, x, geo) : Tensor();
    Tensor db = bias.valid() && bias.requires_grad() ? conv_backward_bias(op, dz, geo) : Tensor();
    return {dx, dw, db};
  });
  return act == Activation::GELU ? gelu(y) : y;
}

}  // namespace

Tensor conv2d(Tensor x, Tensor weight, Tensor bias, Conv2dOptions o, Activation act, Tensor residual) {
  ConvGeometry geo = conv_geometry("conv2d", 2, x, weight, bias, o);
  if (residual.valid()) {
    require_f32("conv2d", residual);
    const Shape want{geo.n, geo.o, geo.oh, geo.ow};
    if (residual.shape() != want)
      fail("conv2d: residual '{}' has shape {}, the output {}", residual.name(), shape_str(residual.shape()),
           shape_str(want));
  }
  return conv("conv2d", x, weight, bias, geo, act, residual);
}

Tensor conv1d(Tensor x, Tensor weight, Tensor bias, int stride, int padding, int dilation, int groups) {
  Conv2dOptions o{1, stride, 0, padding, 1, dilation, groups};
  ConvGeometry geo = conv_geometry("conv1d", 1, x, weight, bias, o);
  Tensor y = conv("conv1d", reshape(x, {geo.n, geo.c, 1, geo.w}), reshape(weight, {geo.o, geo.cg(), 1, geo.kw}), bias,
                  geo, Activation::None, Tensor());
  return reshape(y, {geo.n, geo.o, geo.ow});
}

}  // namespace vkp
