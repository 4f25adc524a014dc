#include "layers/ops/sparsemax.h"

#include <algorithm>
#include <string>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

struct RowsPush {
  uint32_t rows, cols;
};

// A workgroup per row (GPU profile) or an invocation per row (CPU). GPU workgroups stop at 64 invocations: the
// kernels' shared partials hold one slot per subgroup, enough for any subgroup size at 64.
Node row_node(Graph& g, const std::string& op, const std::string& kernel, std::vector<Binding> bindings, int64_t rows,
              int64_t cols) {
  Node n = gpu_profile(g) ? make_node(op, kernel + "_subgroup", std::move(bindings), grid_1d(rows, 1),
                                      {std::min<uint32_t>(row_workgroup_size(cols), 64)})
                          : make_node(op, kernel, std::move(bindings), grid_1d(rows, 64));
  n.set_push(RowsPush{uint32_t(rows), uint32_t(cols)});
  return n;
}

// dz from the forward output p. Second derivatives are not provided: no trainer here needs them.
Tensor sparsemax_backward(Tensor dp, Tensor p) {
  Graph& g = p.graph();
  int64_t cols = p.dim(-1);
  Tensor dz = g.temporary("sparsemax_backward", p.shape());
  g.dispatch(row_node(g, "sparsemax_backward", "sparsemax/backward", {in(dp), in(p), out(dz)}, p.numel() / cols, cols));
  return dz;
}

}  // namespace

Tensor sparsemax(Tensor z) {
  const char* op = "sparsemax";
  Graph& g = graph_of(op, {z});
  require_f32(op, z);
  normalize_axis(op, z, -1);  // rejects rank 0
  int64_t cols = z.dim(-1);
  Tensor p = g.temporary(op, z.shape());
  g.dispatch(row_node(g, op, "sparsemax/forward", {in(z), out(p)}, z.numel() / cols, cols));
  g.record(op, {z}, {p}, [p](const GradList& gp) -> GradList { return {sparsemax_backward(gp[0], p)}; });
  return p;
}

}  // namespace vkp
