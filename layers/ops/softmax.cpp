#include "layers/ops/softmax.h"

#include <string>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

struct RowsPush {
  uint32_t rows, cols;
};

// One node over the rows of length `cols`: a workgroup per row (GPU profile) or an invocation per row (CPU).
Node row_node(Graph& g, const std::string& op, const std::string& kernel, std::vector<Binding> bindings, int64_t rows,
              int64_t cols, bool log) {
  Node n = gpu_profile(g) ? make_node(op, kernel + "_subgroup", std::move(bindings), grid_1d(rows, 1),
                                      {uint32_t(log), row_workgroup_size(cols)})
                          : make_node(op, kernel, std::move(bindings), grid_1d(rows, 64), {uint32_t(log)});
  n.set_push(RowsPush{uint32_t(rows), uint32_t(cols)});
  return n;
}

// dx from the forward output y. Second derivatives are not provided: no trainer here needs them.
Tensor softmax_backward(const char* op, Tensor dy, Tensor y, bool log) {
  Graph& g = y.graph();
  int64_t cols = y.dim(-1);
  std::string name = std::string(op) + "_backward";
  Tensor dx = g.temporary(name, y.shape());
  g.dispatch(row_node(g, name, "softmax/backward", {in(dy), in(y), out(dx)}, y.numel() / cols, cols, log));
  return dx;
}

Tensor softmax_rows(Tensor x, bool log) {
  const char* op = log ? "log_softmax" : "softmax";
  Graph& g = graph_of(op, {x});
  require_f32(op, x);
  normalize_axis(op, x, -1);  // rejects rank 0
  int64_t cols = x.dim(-1);
  Tensor y = g.temporary(op, x.shape());
  g.dispatch(row_node(g, op, "softmax/forward", {in(x), out(y)}, x.numel() / cols, cols, log));
  g.record(op, {x}, {y}, [op, y, log](const GradList& gy) -> GradList { return {softmax_backward(op, gy[0], y, log)}; });
  return y;
}

}  // namespace

Tensor softmax(Tensor x) { return softmax_rows(x, false); }
Tensor log_softmax(Tensor x) { return softmax_rows(x, true); }

}  // namespace vkp
