#include "layers/ops/elementary.h"

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

enum ElementaryFn : uint32_t { kSqrt = 0, kAcos = 1 };

struct ElementaryPush {
  uint32_t count;
  float eps;
};

Tensor elementary_backward(const char* op, Tensor grad_y, Tensor x, Tensor y, ElementaryFn fn, float eps) {
  Graph& g = x.graph();
  Tensor gx = g.temporary(op, x.shape());
  Node n = make_node(op, "elementary/unary_backward", {in(grad_y), in(x), in(y), out(gx)}, grid_1d(x.numel(), 256),
                     {uint32_t(fn)});
  n.set_push(ElementaryPush{uint32_t(x.numel()), eps});
  g.dispatch(std::move(n));
  return gx;
}

Tensor elementary(const char* op, const char* backward_op, Tensor x, ElementaryFn fn, float eps) {
  Graph& g = graph_of(op, {x});
  require_f32(op, x);
  if (!(eps >= 0.0f)) fail("{}: eps {} for '{}' must be >= 0", op, eps, x.name());
  Tensor y = g.temporary(op, x.shape());
  Node n = make_node(op, "elementary/unary", {in(x), out(y)}, grid_1d(x.numel(), 256), {uint32_t(fn)});
  n.set_push(ElementaryPush{uint32_t(x.numel()), eps});
  g.dispatch(std::move(n));
  g.record(op, {x}, {y}, [x, y, fn, eps, backward_op](const GradList& gy) -> GradList {
    return {elementary_backward(backward_op, gy[0], x, y, fn, eps)};
  });
  return y;
}

}  // namespace

Tensor sqrt_eps(Tensor x, float eps) { return elementary("sqrt_eps", "sqrt_eps_backward", x, kSqrt, eps); }

Tensor acos_clamped(Tensor x, float eps) {
  if (!(eps < 1.0f)) fail("acos_clamped: eps {} must be below 1", eps);
  return elementary("acos_clamped", "acos_clamped_backward", x, kAcos, eps);
}

}  // namespace vkp
