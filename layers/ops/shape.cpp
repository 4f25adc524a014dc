#include "layers/ops/shape.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

constexpr int kMaxCopyRank = 6;

struct CopyPush {
  uint32_t count = 0, src_offset = 0, dst_offset = 0;
  uint32_t dims[kMaxCopyRank] = {};
  uint32_t src_strides[kMaxCopyRank] = {};
  uint32_t dst_strides[kMaxCopyRank] = {};
};

struct IndexPush {
  uint32_t outer, n, m, inner;
};

struct FillPush {
  uint32_t count;
  float value;
};

// Element strides of a row-major tensor of `shape`.
std::vector<int64_t> contiguous_strides(const Shape& shape) {
  std::vector<int64_t> s(shape.size(), 1);
  for (size_t d = shape.size(); d-- > 1;) s[d - 1] = s[d] * shape[d];
  return s;
}

std::string list_str(const std::vector<int>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

// The kernels index with 32-bit words.
void require_u32_count(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > std::numeric_limits<uint32_t>::max())
    fail("{}: '{}' of shape {} has more elements than 32-bit indexing allows", op, t.name(), shape_str(t.shape()));
}

// One strided copy: every coordinate of `dims` maps to a source and a destination element.
struct CopyLayout {
  Shape dims;
  std::vector<int64_t> src_strides, dst_strides;
  int64_t src_offset = 0, dst_offset = 0;
};

// Drops unit axes and merges neighbours that are contiguous on both sides, so the kernel does fewer divisions
// and layouts above rank 6 still fit when they collapse.
CopyLayout collapse(const CopyLayout& in) {
  CopyLayout out;
  out.src_offset = in.src_offset;
  out.dst_offset = in.dst_offset;
  for (size_t d = 0; d < in.dims.size(); ++d) {
    if (in.dims[d] == 1) continue;
    if (!out.dims.empty() && out.src_strides.back() == in.src_strides[d] * in.dims[d] &&
        out.dst_strides.back() == in.dst_strides[d] * in.dims[d]) {
      out.dims.back() *= in.dims[d];
      out.src_strides.back() = in.src_strides[d];
      out.dst_strides.back() = in.dst_strides[d];
      continue;
    }
    out.dims.push_back(in.dims[d]);
    out.src_strides.push_back(in.src_strides[d]);
    out.dst_strides.push_back(in.dst_strides[d]);
  }
  if (out.dims.empty()) {
    out.dims = {1};
    out.src_strides = {1};
    out.dst_strides = {1};
  }
  return out;
}

bool is_plain_copy(const CopyLayout& c) {
  return c.dims.size() == 1 && c.src_strides[0] == 1 && c.dst_strides[0] == 1 && c.src_offset == 0 &&
         c.dst_offset == 0;
}

// Whether `c` moves whole blocks of 8 words: the innermost dimension contiguous on both sides, every other
// stride and both offsets multiples of 8.
bool copies_blocks(const CopyLayout& c) {
  size_t last = c.dims.size() - 1;
  if (c.dims[last] % 8 != 0 || c.src_strides[last] != 1 || c.dst_strides[last] != 1) return false;
  if (c.src_offset % 8 != 0 || c.dst_offset % 8 != 0) return false;
  for (size_t d = 0; d < last; ++d)
    if (c.src_strides[d] % 8 != 0 || c.dst_strides[d] % 8 != 0) return false;
  return true;
}

void dispatch_copy(const std::string& op, Tensor src, Tensor dst, const CopyLayout& layout) {
  CopyLayout c = collapse(layout);
  if (c.dims.size() > size_t(kMaxCopyRank))
    fail("{}: copying '{}' of shape {} needs a rank-{} strided copy, more than the {} supported", op, src.name(),
         shape_str(src.shape()), c.dims.size(), kMaxCopyRank);
  // CPU profile: 8-word blocks where the layout allows (lavapipe pays the index arithmetic per invocation).
  Graph& g = dst.graph();
  const bool blocks = !gpu_profile(g) && g.device().profile().int64 && copies_blocks(c);
  if (blocks) {
    c.dims.back() /= 8;
    for (size_t d = 0; d + 1 < c.dims.size(); ++d) c.src_strides[d] /= 8, c.dst_strides[d] /= 8;
    c.src_offset /= 8, c.dst_offset /= 8;
  }
  CopyPush p;
  p.count = uint32_t(numel(c.dims));
  p.src_offset = uint32_t(c.src_offset);
  p.dst_offset = uint32_t(c.dst_offset);
  for (size_t d = 0; d < c.dims.size(); ++d) {
    p.dims[d] = uint32_t(c.dims[d]);
    p.src_strides[d] = uint32_t(c.src_strides[d]);
    p.dst_strides[d] = uint32_t(c.dst_strides[d]);
  }
  Node n = make_node(op, blocks ? "shape/strided_copy_blocks" : "shape/strided_copy", {in(src), out(dst)},
                     grid_1d(p.count, blocks ? 64 : 256), {uint32_t(c.dims.size())});
  n.set_push(p);
  // Float sources as texels (integer words would pass through a float fetch).
  if (src.dtype() == DType::F32) read_as_texels(g, n, {0}, blocks ? 4 : 1);
  g.dispatch(std::move(n));
}

Tensor zeros_like(const std::string& op, Tensor like) {
  Graph& g = like.graph();
  Tensor z = g.temporary(op, like.shape(), like.dtype());
  Node n = make_node(op, "runtime/fill", {out(z)}, grid_1d(z.numel(), 256));
  n.set_push(FillPush{uint32_t(z.numel()), 0.0f});
  g.dispatch(std::move(n));
  return z;
}

Tensor permute_as(const char* op, Tensor x, std::vector<int> order) {
  Graph& g = graph_of(op, {x});
  require_u32_count(op, x);
  const int r = x.rank();
  std::vector<int> given = order;
  bool valid = int(order.size()) == r;
  std::vector<bool> seen(size_t(r), false);
  for (int& a : order) {
    if (!valid) break;
    if (a < 0) a += r;
    valid = a >= 0 && a < r && !seen[size_t(a)];
    if (valid) seen[size_t(a)] = true;
  }
  if (!valid)
    fail("{}: order {} is not a permutation of the {} axes of '{}' of shape {}", op, list_str(given), r, x.name(),
         shape_str(x.shape()));
  const Shape xs = x.shape();
  std::vector<int64_t> x_strides = contiguous_strides(xs);
  CopyLayout layout;
  for (int d = 0; d < r; ++d) {
    layout.dims.push_back(xs[size_t(order[size_t(d)])]);
    layout.src_strides.push_back(x_strides[size_t(order[size_t(d)])]);
  }
  layout.dst_strides = contiguous_strides(layout.dims);
  // Only unit axes move: the bytes are already in order, a view does it.
  if (is_plain_copy(collapse(layout))) return reshape(x, layout.dims);

  Tensor y = g.temporary(op, layout.dims, x.dtype());
  dispatch_copy(op, x, y, layout);
  std::vector<int> inverse(static_cast<size_t>(r));
  for (int d = 0; d < r; ++d) inverse[size_t(order[size_t(d)])] = d;
  g.record(op, {x}, {y}, [inverse](const GradList& gy) -> GradList { return {permute(gy[0], inverse)}; });
  return y;
}

// The values of a 1-D i32 index tensor when the host can know them now: constants always, and in eager mode
// every tensor (its producer has already run).
bool host_indices(Graph& g, const Tensor& index, std::vector<int32_t>& values) {
  int root = index.id();
  while (g.info(root).view_of >= 0) root = g.info(root).view_of;
  const TensorInfo& base = g.info(root);
  if (base.role == TensorRole::Constant) {
    values.resize(size_t(index.numel()));
    std::memcpy(values.data(), base.constant_data.data(), values.size() * 4);
    return true;
  }
  if (g.eager()) {
    values = g.read_int(index);
    return true;
  }
  return false;
}

Tensor index_select_backward(Tensor grad_y, Tensor index, const Shape& x_shape, int axis) {
  Graph& g = grad_y.graph();
  int64_t outer = 1, inner = 1;
  for (int d = 0; d < axis; ++d) outer *= x_shape[size_t(d)];
  for (size_t d = size_t(axis) + 1; d < x_shape.size(); ++d) inner *= x_shape[d];
  Tensor gx = g.temporary("index_select_backward", x_shape);
  Node n = make_node("index_select_backward", "shape/index_select_backward", {in(grad_y), in(index), out(gx)},
                     grid_1d(gx.numel(), 256));
  n.set_push(IndexPush{uint32_t(outer), uint32_t(x_shape[size_t(axis)]), uint32_t(index.numel()), uint32_t(inner)});
  g.dispatch(std::move(n));
  return gx;
}

}  // namespace

Tensor reshape(Tensor x, Shape shape) {
  Graph& g = graph_of("reshape", {x});
  int64_t known = 1;
  int infer = -1;
  for (size_t d = 0; d < shape.size(); ++d) {
    if (shape[d] == -1) {
      if (infer >= 0) fail("reshape of '{}': more than one -1 in {}", x.name(), shape_str(shape));
      infer = int(d);
    } else {
      known *= shape[d];
    }
  }
  if (infer >= 0) {
    if (known <= 0 || x.numel() % known != 0)
      fail("reshape of '{}': shape {} cannot hold {} elements", x.name(), shape_str(shape), x.numel());
    shape[size_t(infer)] = x.numel() / known;
  }
  if (shape == x.shape()) return x;
  Tensor y = g.view(x, shape);
  g.record("reshape", {x}, {y}, [x](const GradList& gy) -> GradList { return {reshape(gy[0], x.shape())}; });
  return y;
}

Tensor flatten(Tensor x, int start_axis) {
  graph_of("flatten", {x});
  int a = normalize_axis("flatten", x, start_axis);
  Shape s = x.shape();
  Shape out(s.begin(), s.begin() + a);
  out.push_back(numel(Shape(s.begin() + a, s.end())));
  return reshape(x, out);
}

Tensor permute(Tensor x, std::vector<int> order) { return permute_as("permute", x, std::move(order)); }

Tensor transpose(Tensor x, int a, int b) {
  graph_of("transpose", {x});
  int na = normalize_axis("transpose", x, a), nb = normalize_axis("transpose", x, b);
  std::vector<int> order(static_cast<size_t>(x.rank()));
  for (int d = 0; d < x.rank(); ++d) order[size_t(d)] = d;
  std::swap(order[size_t(na)], order[size_t(nb)]);
  return permute_as("transpose", x, order);
}

Tensor concat(const std::vector<Tensor>& xs, int axis) {
  if (xs.empty()) fail("concat: no inputs");
  Graph* gp = nullptr;
  for (const Tensor& t : xs) {
    if (!t.valid()) fail("concat: an input is an invalid tensor");
    if (gp && &t.graph() != gp) fail("concat: operands belong to different graphs");
    gp = &t.graph();
  }
  Graph& g = *gp;
  const Tensor& first = xs[0];
  const int ax = normalize_axis("concat", first, axis);
  const Shape ref = first.shape();
  std::string expected = "[";
  for (size_t d = 0; d < ref.size(); ++d)
    expected += (d ? ", " : "") + (int(d) == ax ? std::string("*") : std::to_string(ref[d]));
  expected += "]";
  Shape shape = ref;
  shape[size_t(ax)] = 0;
  for (const Tensor& t : xs) {
    Shape s = t.shape();
    bool match = s.size() == ref.size();
    for (size_t d = 0; match && d < s.size(); ++d) match = int(d) == ax || s[d] == ref[d];
    if (!match)
      fail("concat: '{}' has shape {}, expected {} with matching dims except axis {}", t.name(), shape_str(s),
           expected, ax);
    if (t.dtype() != first.dtype())
      fail("concat: '{}' is {}, '{}' is {}; inputs must share a dtype", t.name(), dtype_name(t.dtype()), first.name(),
           dtype_name(first.dtype()));
    shape[size_t(ax)] += s[size_t(ax)];
  }
  if (xs.size() == 1) return first;

  Tensor y = g.temporary("concat", shape, first.dtype());
  require_u32_count("concat", y);
  const std::vector<int64_t> y_strides = contiguous_strides(shape);
  std::vector<int64_t> offsets;
  int64_t offset = 0;
  for (const Tensor& t : xs) {
    // Each input fills its own slab of the output; the slabs are disjoint.
    CopyLayout layout;
    layout.dims = t.shape();
    layout.src_strides = contiguous_strides(layout.dims);
    layout.dst_strides = y_strides;
    layout.dst_offset = offset * y_strides[size_t(ax)];
    dispatch_copy("concat", t, y, layout);
    offsets.push_back(offset);
    offset += t.dim(ax);
  }
  g.record("concat", xs, {y}, [xs, offsets, ax](const GradList& gy) -> GradList {
    GradList grads;
    for (size_t k = 0; k < xs.size(); ++k)
      grads.push_back(xs[k].requires_grad() ? slice(gy[0], ax, offsets[k], offsets[k] + xs[k].dim(ax)) : Tensor());
    return grads;
  });
  return y;
}

Tensor slice(Tensor x, int axis, int64_t start, int64_t end, int64_t step) {
  Graph& g = graph_of("slice", {x});
  require_u32_count("slice", x);
  const int ax = normalize_axis("slice", x, axis);
  const int64_t dim = x.dim(ax);
  if (step < 1)
    fail("slice: step {} for '{}' of shape {} must be at least 1", step, x.name(), shape_str(x.shape()));
  int64_t s = std::clamp<int64_t>(start < 0 ? start + dim : start, 0, dim);
  int64_t e = std::clamp<int64_t>(end < 0 ? end + dim : end, 0, dim);
  int64_t count = e > s ? (e - s + step - 1) / step : 0;
  if (count == 0)
    fail("slice: start {}, end {}, step {} select no element of axis {} (size {}) of '{}' of shape {}", start, end,
         step, ax, dim, x.name(), shape_str(x.shape()));
  if (count == dim) return x;  // start 0, step 1, the whole axis

  Shape shape = x.shape();
  shape[size_t(ax)] = count;
  Tensor y = g.temporary("slice", shape, x.dtype());
  // Source coordinates of the selected elements: the axis stride scaled by the step, offset by the start.
  std::vector<int64_t> strided = contiguous_strides(x.shape());
  const int64_t offset = s * strided[size_t(ax)];
  strided[size_t(ax)] *= step;
  CopyLayout layout{shape, strided, contiguous_strides(shape), offset, 0};
  dispatch_copy("slice", x, y, layout);
  g.record("slice", {x}, {y}, [x, shape, strided, offset](const GradList& gy) -> GradList {
    // The gradient lands at the same strided positions of a zeroed tensor of x's shape.
    Tensor gx = zeros_like("slice_backward", x);
    dispatch_copy("slice_backward", gy[0], gx, CopyLayout{shape, contiguous_strides(shape), strided, 0, offset});
    return {gx};
  });
  return y;
}

Tensor index_select(Tensor x, int axis, Tensor index) {
  Graph& g = graph_of("index_select", {x, index});
  if (index.dtype() != DType::I32 || index.rank() != 1)
    fail("index_select: index '{}' must be a 1-D i32 tensor, is {} of shape {}", index.name(),
         dtype_name(index.dtype()), shape_str(index.shape()));
  require_u32_count("index_select", x);
  const int ax = normalize_axis("index_select", x, axis);
  const Shape xs = x.shape();
  const int64_t n = xs[size_t(ax)], m = index.numel();
  std::vector<int32_t> values;
  if (host_indices(g, index, values))
    for (size_t j = 0; j < values.size(); ++j)
      if (values[j] < 0 || values[j] >= n)
        fail("index_select: index '{}' holds {} at position {}, outside [0, {}) for axis {} of '{}' of shape {}",
             index.name(), values[j], j, n, ax, x.name(), shape_str(xs));

  int64_t outer = 1, inner = 1;
  for (int d = 0; d < ax; ++d) outer *= xs[size_t(d)];
  for (size_t d = size_t(ax) + 1; d < xs.size(); ++d) inner *= xs[d];
  Shape shape = xs;
  shape[size_t(ax)] = m;
  Tensor y = g.temporary("index_select", shape, x.dtype());
  require_u32_count("index_select", y);
  Node node = make_node("index_select", "shape/index_select", {in(x), in(index), out(y)}, grid_1d(y.numel(), 256));
  node.set_push(IndexPush{uint32_t(outer), uint32_t(n), uint32_t(m), uint32_t(inner)});
  g.dispatch(std::move(node));
  g.record("index_select", {x, index}, {y}, [index, xs, ax](const GradList& gy) -> GradList {
    return {index_select_backward(gy[0], index, xs, ax), Tensor()};
  });
  return y;
}

std::vector<Tensor> unbind(Tensor x, int axis) {
  Graph& g = graph_of("unbind", {x});
  require_u32_count("unbind", x);
  const int ax = normalize_axis("unbind", x, axis);
  const Shape xs = x.shape();
  const std::vector<int64_t> x_strides = contiguous_strides(xs);
  Shape shape = xs;
  shape.erase(shape.begin() + ax);
  std::vector<int64_t> strides = x_strides;
  strides.erase(strides.begin() + ax);
  // Slab k of x seen as a tensor of `shape`: x's strides without the axis, offset by k of its stride.
  auto slab = [shape, strides, stride = x_strides[size_t(ax)]](int64_t k, bool to_x) {
    CopyLayout c{shape, strides, contiguous_strides(shape), k * stride, 0};
    if (to_x) std::swap(c.src_strides, c.dst_strides), std::swap(c.src_offset, c.dst_offset);
    return c;
  };
  std::vector<Tensor> ys;
  for (int64_t k = 0; k < xs[size_t(ax)]; ++k) {
    ys.push_back(g.temporary("unbind", shape, x.dtype()));
    dispatch_copy("unbind", x, ys.back(), slab(k, false));
  }
  g.record("unbind", {x}, ys, [x, slab](const GradList& gy) -> GradList {
    Graph& graph = x.graph();
    bool complete = std::all_of(gy.begin(), gy.end(), [](const Tensor& t) { return t.valid(); });
    Tensor gx = complete ? graph.temporary("unbind_backward", x.shape(), x.dtype()) : zeros_like("unbind_backward", x);
    for (size_t k = 0; k < gy.size(); ++k)
      if (gy[k].valid()) dispatch_copy("unbind_backward", gy[k], gx, slab(int64_t(k), true));
    return {gx};
  });
  return ys;
}

}  // namespace vkp
