#include "layers/ops/deformable_attention.h"

#include <limits>
#include <string>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

constexpr const char* kOp = "ms_deform_attn";
constexpr size_t kMaxLevels = 8;  // MAX_LEVELS in sampling.glsl: the level table fills the push constants

// sampling.glsl's push constants.
struct DeformPush {
  uint32_t batch, queries, spatial, heads;
  uint32_t cells;
  uint32_t level_h[kMaxLevels];
  uint32_t level_w[kMaxLevels];
  uint32_t level_start[kMaxLevels];
};
static_assert(sizeof(DeformPush) <= 128);

struct FillPush {
  uint32_t count;
  float value;
};

// Everything the forward and the backward share.
struct DeformAttn {
  Tensor value, locations, weights, out;
  int64_t batch = 0, spatial = 0, heads = 0, dim = 0, queries = 0, levels = 0, points = 0;
  DeformPush push{};
  DeformValueGrad value_grad = DeformValueGrad::Deterministic;
  // The row kernels' variant: "_int64" reads rows as u64vec4 blocks of 8 floats (sampling.glsl), the plain
  // one as vec4 blocks, for devices without shaderInt64 and for D not a multiple of 8.
  std::string rows;

  std::vector<uint32_t> spec(std::vector<uint32_t> extra = {}) const {
    std::vector<uint32_t> s = {uint32_t(dim), uint32_t(levels), uint32_t(points)};
    s.insert(s.end(), extra.begin(), extra.end());
    return s;
  }
  int64_t query_rows() const { return batch * queries * heads; }  // (n, q, m)
  int64_t samples() const { return query_rows() * levels * points; }
};

Node deform_node(const DeformAttn& a, const std::string& op, const std::string& kernel, std::vector<Binding> bindings,
                 int64_t invocations, uint32_t local_size, std::vector<uint32_t> extra_spec = {}) {
  Node n = make_node(op, "deformable_attention/" + kernel, std::move(bindings), grid_1d(invocations, local_size),
                     a.spec(std::move(extra_spec)));
  n.set_push(a.push);
  return n;
}

Tensor zeros(Graph& g, const std::string& name, const Shape& shape) {
  Tensor z = g.temporary(name, shape);
  Node n = make_node(name, "runtime/fill", {out(z)}, grid_1d(z.numel(), 256));
  n.set_push(FillPush{uint32_t(z.numel()), 0.0f});
  g.dispatch(std::move(n));
  return z;
}

// Gradients of value, sampling locations and attention weights. Second derivatives are not provided.
GradList deform_backward(const DeformAttn& a, Tensor grad_out) {
  Graph& g = a.value.graph();
  const std::string op = std::string(kOp) + "_backward";
  bool value_grad = a.value.requires_grad();
  bool atomic = value_grad && a.value_grad == DeformValueGrad::Atomic;
  Tensor grad_locations = g.temporary(op + ".sampling_locations", a.locations.shape());
  Tensor grad_weights = g.temporary(op + ".attention_weights", a.weights.shape());
  std::vector<Binding> b = {in(a.value),  in(a.locations),     in(a.weights),
                            in(grad_out), out(grad_locations), out(grad_weights)};
  Tensor grad_value;
  if (atomic) {
    grad_value = zeros(g, op + ".value", a.value.shape());
    b.push_back(inout(grad_value));
    g.dispatch(
        deform_node(a, op + "_sample", "backward_sample_atomic" + a.rows, std::move(b), a.query_rows(), 64, {1}));
  } else {
    // Without a value gradient the cell and coefficient bindings are never written: placeholders.
    Tensor cells = value_grad ? g.temporary(op + ".cells", a.weights.shape(), DType::I32) : Tensor();
    Tensor coef = value_grad ? g.temporary(op + ".coefficients", {a.samples(), 4}) : Tensor();
    b.push_back(value_grad ? out(cells) : in(a.weights));
    b.push_back(value_grad ? out(coef) : in(a.weights));
    g.dispatch(deform_node(a, op + "_sample", "backward_sample" + a.rows, std::move(b), a.query_rows(), 64,
                           {uint32_t(value_grad)}));
    if (value_grad) {
      Tensor bucket_end = g.temporary(op + ".bucket_end", {a.batch * a.heads, int64_t(a.push.cells)}, DType::U32);
      Tensor sorted = g.temporary(op + ".sorted", {a.batch * a.heads * a.levels, a.queries * a.points}, DType::U32);
      g.dispatch(deform_node(a, op + "_buckets", "bucket_build", {in(cells), out(bucket_end), out(sorted)},
                             a.levels * a.batch * a.heads, 8));
      grad_value = g.temporary(op + ".value", a.value.shape());
      g.dispatch(deform_node(a, op + "_value", "backward_value_gather" + a.rows,
                             {in(grad_out), in(coef), in(bucket_end), in(sorted), out(grad_value)},
                             a.batch * a.spatial * a.heads, 64));
    }
  }
  return {grad_value, a.locations.requires_grad() ? grad_locations : Tensor(),
          a.weights.requires_grad() ? grad_weights : Tensor()};
}

}  // namespace

std::vector<int64_t> level_start_index(const std::vector<SpatialShape>& spatial_shapes) {
  std::vector<int64_t> starts;
  int64_t s = 0;
  for (const SpatialShape& level : spatial_shapes) {
    starts.push_back(s);
    s += level.h * level.w;
  }
  return starts;
}

int64_t total_spatial_size(const std::vector<SpatialShape>& spatial_shapes) {
  int64_t s = 0;
  for (const SpatialShape& level : spatial_shapes) s += level.h * level.w;
  return s;
}

DeformValueGrad resolve_value_grad(const DeviceProfile& profile, DeformValueGrad requested) {
  if (!profile.float32_atomic_add) return DeformValueGrad::Deterministic;
  if (requested == DeformValueGrad::Auto)
    return profile.kernel_profile == KernelProfile::Gpu ? DeformValueGrad::Atomic : DeformValueGrad::Deterministic;
  return requested;
}

Tensor ms_deform_attn_core(Tensor value, const std::vector<SpatialShape>& spatial_shapes, Tensor sampling_locations,
                           Tensor attention_weights, DeformAttnOptions options) {
  if (!value.valid() || !sampling_locations.valid() || !attention_weights.valid())
    fail("{}: value, sampling_locations and attention_weights must all be valid tensors", kOp);
  Graph& g = graph_of(kOp, {value, sampling_locations, attention_weights});
  for (const Tensor& t : {value, sampling_locations, attention_weights}) require_f32(kOp, t);
  const Shape vs = value.shape(), ls = sampling_locations.shape(), ws = attention_weights.shape();
  if (vs.size() != 4) fail("{}: value '{}' has shape {}, expected [N, S, M, D]", kOp, value.name(), shape_str(vs));
  if (spatial_shapes.empty() || spatial_shapes.size() > kMaxLevels)
    fail("{}: {} spatial shapes given for value '{}', expected 1 to {} levels", kOp, spatial_shapes.size(),
         value.name(), kMaxLevels);
  for (size_t l = 0; l < spatial_shapes.size(); ++l) {
    const SpatialShape& s = spatial_shapes[l];
    if (s.h < 1 || s.w < 1 || s.h >= 65535 || s.w >= 65535)
      fail("{}: level {} of value '{}' has spatial shape {}x{}, expected 1 to 65534 per side", kOp, l, value.name(),
           s.h, s.w);
  }
  int64_t spatial = total_spatial_size(spatial_shapes);
  if (vs[1] != spatial)
    fail("{}: value '{}' has S = {} (shape {}), but the {} spatial shapes sum to {}", kOp, value.name(), vs[1],
         shape_str(vs), spatial_shapes.size(), spatial);

  DeformAttn a;
  a.value = value, a.locations = sampling_locations, a.weights = attention_weights;
  a.batch = vs[0], a.spatial = spatial, a.heads = vs[2], a.dim = vs[3];
  a.levels = int64_t(spatial_shapes.size());
  if (ls.size() != 6 || ls[0] != a.batch || ls[2] != a.heads || ls[3] != a.levels || ls[5] != 2)
    fail("{}: sampling_locations '{}' has shape {}, expected [N, Q, M, L, P, 2] with N = {}, M = {}, L = {} (value {})",
         kOp, sampling_locations.name(), shape_str(ls), a.batch, a.heads, a.levels, shape_str(vs));
  a.queries = ls[1], a.points = ls[4];
  Shape expected_weights = {a.batch, a.queries, a.heads, a.levels, a.points};
  if (ws != expected_weights)
    fail("{}: attention_weights '{}' has shape {}, expected [N, Q, M, L, P] = {} (sampling_locations {})", kOp,
         attention_weights.name(), shape_str(ws), shape_str(expected_weights), shape_str(ls));
  int64_t cells = 0;
  for (const SpatialShape& s : spatial_shapes) cells += (s.h + 1) * (s.w + 1);
  constexpr int64_t kIndexLimit = std::numeric_limits<uint32_t>::max();
  if (value.numel() > kIndexLimit || a.samples() * 4 > kIndexLimit || a.query_rows() * a.dim > kIndexLimit ||
      a.batch * a.heads * cells > kIndexLimit)
    fail("{}: value {} and sampling_locations {} exceed the kernels' 32-bit indices", kOp, shape_str(vs),
         shape_str(ls));

  a.push.batch = uint32_t(a.batch), a.push.queries = uint32_t(a.queries);
  a.push.spatial = uint32_t(a.spatial), a.push.heads = uint32_t(a.heads);
  a.push.cells = uint32_t(cells);
  std::vector<int64_t> starts = level_start_index(spatial_shapes);
  for (size_t l = 0; l < spatial_shapes.size(); ++l) {
    a.push.level_h[l] = uint32_t(spatial_shapes[l].h);
    a.push.level_w[l] = uint32_t(spatial_shapes[l].w);
    a.push.level_start[l] = uint32_t(starts[l]);
  }
  a.value_grad = resolve_value_grad(g.device().profile(), options.value_grad);
  a.rows = g.device().profile().int64 && a.dim % 8 == 0 ? "_int64" : "";

  a.out = g.temporary(kOp, {a.batch, a.queries, a.heads * a.dim});
  g.dispatch(deform_node(a, kOp, "forward" + a.rows,
                         {in(value), in(sampling_locations), in(attention_weights), out(a.out)}, a.query_rows(), 64));
  g.record(kOp, {value, sampling_locations, attention_weights}, {a.out},
           [a](const GradList& gy) -> GradList { return deform_backward(a, gy[0]); });
  return a.out;
}

}  // namespace vkp
