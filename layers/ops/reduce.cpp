#include "layers/ops/reduce.h"

#include <algorithm>

#include "layers/ops/eltwise.h"
#include "layers/ops/op_support.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

struct RowsPush {
  uint32_t outer, reduce, inner;
  float scale;
};

// One dispatch: sums axes [begin, end) of `x` (a contiguous run), keeping them as size 1.
Tensor reduce_run(const char* op, Tensor x, int begin, int end, float scale_by) {
  Graph& g = x.graph();
  const Shape& s = x.shape();
  int64_t outer = 1, r = 1, inner = 1;
  for (int d = 0; d < begin; ++d) outer *= s[size_t(d)];
  for (int d = begin; d < end; ++d) r *= s[size_t(d)];
  for (int d = end; d < int(s.size()); ++d) inner *= s[size_t(d)];
  Shape out_shape = s;
  for (int d = begin; d < end; ++d) out_shape[size_t(d)] = 1;
  Tensor y = g.temporary(op, out_shape);
  int64_t outputs = outer * inner;
  bool per_workgroup = gpu_profile(g) && r >= 64;
  Node n = per_workgroup ? make_node(op, "reduce/sum_rows_subgroup", {in(x), out(y)}, grid_1d(outputs, 1))
                         : make_node(op, "reduce/sum_rows", {in(x), out(y)}, grid_1d(outputs, 64));
  n.set_push(RowsPush{uint32_t(outer), uint32_t(r), uint32_t(inner), scale_by});
  read_as_texels(g, n, {0});
  g.dispatch(std::move(n));
  return y;
}

Tensor reduce(const char* op, Tensor x, std::vector<int> axes, bool keepdim, bool average) {
  graph_of(op, {x});
  require_f32(op, x);
  if (axes.empty())
    for (int d = 0; d < x.rank(); ++d) axes.push_back(d);
  for (int& a : axes) a = normalize_axis(op, x, a);
  std::sort(axes.begin(), axes.end());
  axes.erase(std::unique(axes.begin(), axes.end()), axes.end());
  int64_t count = 1;
  for (int a : axes) count *= x.shape()[size_t(a)];
  float scale_by = average ? float(1.0 / double(count)) : 1.0f;

  // Contiguous runs of reduced axes, each one dispatch; the scale rides on the first.
  Tensor y = x;
  bool scaled = false;
  for (size_t i = axes.size(); i-- > 0;) {
    int end = axes[i] + 1, begin = axes[i];
    while (i > 0 && axes[i - 1] == begin - 1) begin = axes[--i];
    y = reduce_run(op, y, begin, end, scaled ? 1.0f : scale_by);
    scaled = true;
  }
  Shape kept = y.shape();
  Shape squeezed;
  for (int d = 0; d < x.rank(); ++d)
    if (!std::binary_search(axes.begin(), axes.end(), d)) squeezed.push_back(x.shape()[size_t(d)]);
  if (squeezed.empty()) squeezed = {1};
  Tensor result = keepdim || y.shape() == squeezed ? y : x.graph().view(y, squeezed);  // recorded below
  if (result == x) result = scale(x, 1.0f);  // no axis to reduce: still a new tensor
  x.graph().record(op, {x}, {result}, [x, kept, scale_by](const GradList& gy) -> GradList {
    Tensor g = gy[0];
    if (g.shape() != kept) g = g.graph().view(g, kept);
    Tensor gx = expand(g, x.shape());
    return {scale_by == 1.0f ? gx : scale(gx, scale_by)};
  });
  return result;
}

}  // namespace

Tensor sum(Tensor x, std::vector<int> axes, bool keepdim) { return reduce("sum", x, std::move(axes), keepdim, false); }
Tensor mean(Tensor x, std::vector<int> axes, bool keepdim) { return reduce("mean", x, std::move(axes), keepdim, true); }

Tensor sum_to(Tensor x, const Shape& shape) {
  if (x.shape() == shape) return x;
  Shape target = broadcast_shapes("sum_to", shape, x.shape());
  if (target != x.shape())
    fail("sum_to: shape {} does not broadcast to '{}' of shape {}", shape_str(shape), x.name(), shape_str(x.shape()));
  std::vector<int> axes;
  size_t lead = x.shape().size() - shape.size();
  for (size_t d = 0; d < x.shape().size(); ++d)
    if (d < lead || (shape[d - lead] == 1 && x.shape()[d] != 1)) axes.push_back(int(d));
  Tensor y = sum(x, axes, true);
  return y.shape() == shape ? y : reshape(y, shape);
}

}  // namespace vkp
