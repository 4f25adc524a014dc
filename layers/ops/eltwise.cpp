#include "layers/ops/eltwise.h"

#include <algorithm>

#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"

namespace vkp {

using namespace ops;

namespace {

constexpr int kMaxRank = 6;

struct BroadcastPush {
  uint32_t count = 0, rank = 0;
  uint32_t dims[kMaxRank] = {};
  uint32_t a_strides[kMaxRank] = {};
  uint32_t b_strides[kMaxRank] = {};
};

// Strides of `shape` right-aligned into `out`, 0 along axes where it broadcasts.
void broadcast_strides(const Shape& shape, const Shape& out, uint32_t* strides) {
  size_t offset = out.size() - shape.size();
  uint32_t stride = 1;
  for (size_t d = out.size(); d-- > 0;) {
    int64_t dim = d >= offset ? shape[d - offset] : 1;
    strides[d] = dim == 1 ? 0 : stride;
    stride *= uint32_t(dim);
  }
}

BroadcastPush broadcast_push(const char* op, const Shape& a, const Shape& b, const Shape& out) {
  if (out.size() > kMaxRank) fail("{}: rank {} exceeds the supported {}", op, out.size(), kMaxRank);
  BroadcastPush p;
  p.count = uint32_t(numel(out));
  p.rank = uint32_t(out.size());
  for (size_t d = 0; d < out.size(); ++d) p.dims[d] = uint32_t(out[d]);
  broadcast_strides(a, out, p.a_strides);
  broadcast_strides(b, out, p.b_strides);
  return p;
}

enum BinaryOp { kAdd = 0, kSub = 1, kMul = 2, kDiv = 3 };
const char* kBinaryNames[] = {"add", "sub", "mul", "div"};

Tensor binary(Tensor a, Tensor b, BinaryOp op) {
  const char* name = kBinaryNames[op];
  Graph& g = graph_of(name, {a, b});
  require_f32(name, a);
  require_f32(name, b);
  Shape shape = broadcast_shapes(name, a.shape(), b.shape());
  Tensor y = g.temporary(name, shape);
  bool same = a.shape() == b.shape();
  const bool blocks = same && elementwise_blocks(g, y.numel());
  Node n = make_node(name, "eltwise/binary", {in(a), in(b), out(y)}, grid_1d(blocks ? y.numel() / 8 : y.numel(), 256),
                     {uint32_t(op), uint32_t(same), uint32_t(blocks)});
  n.set_push(broadcast_push(name, a.shape(), b.shape(), shape));
  read_as_texels(g, n, {0, 1});
  g.dispatch(std::move(n));
  g.record(name, {a, b}, {y}, [a, b, op](const GradList& gy) -> GradList {
    Tensor go = gy[0];
    Tensor ga, gb;
    switch (op) {
      case kAdd: ga = go, gb = go; break;
      case kSub: ga = go, gb = scale(go, -1.0f); break;
      case kMul:
        if (a.requires_grad()) ga = mul(go, b);
        if (b.requires_grad()) gb = mul(go, a);
        break;
      case kDiv:
        if (a.requires_grad()) ga = div(go, b);
        if (b.requires_grad()) gb = scale(div(mul(go, a), mul(b, b)), -1.0f);  // -g a / b^2
        break;
    }
    if (ga.valid() && a.requires_grad()) ga = sum_to(ga, a.shape());
    if (gb.valid() && b.requires_grad()) gb = sum_to(gb, b.shape());
    return {a.requires_grad() ? ga : Tensor(), b.requires_grad() ? gb : Tensor()};
  });
  return y;
}

struct UnaryPush {
  uint32_t count;
  float alpha;
  float beta;
};

}  // namespace

const char* activation_name(Activation act) {
  switch (act) {
    case Activation::None: return "identity";
    case Activation::ReLU: return "relu";
    case Activation::ELU: return "elu";
    case Activation::GELU: return "gelu";
    case Activation::Sigmoid: return "sigmoid";
    case Activation::Tanh: return "tanh";
  }
  return "?";
}

Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b) {
  Shape out(std::max(a.size(), b.size()));
  for (size_t i = 0; i < out.size(); ++i) {
    int64_t da = i < out.size() - a.size() ? 1 : a[i - (out.size() - a.size())];
    int64_t db = i < out.size() - b.size() ? 1 : b[i - (out.size() - b.size())];
    if (da != db && da != 1 && db != 1)
      fail("{}: shapes {} and {} do not broadcast (axis {}: {} vs {})", op, shape_str(a), shape_str(b), i, da, db);
    out[i] = std::max(da, db);
  }
  return out;
}

Tensor add(Tensor a, Tensor b) { return binary(a, b, kAdd); }
Tensor sub(Tensor a, Tensor b) { return binary(a, b, kSub); }
Tensor mul(Tensor a, Tensor b) { return binary(a, b, kMul); }
Tensor div(Tensor a, Tensor b) { return binary(a, b, kDiv); }

Tensor scale(Tensor x, float alpha, float beta) {
  Graph& g = graph_of("scale", {x});
  require_f32("scale", x);
  Tensor y = g.temporary("scale", x.shape());
  Node n = make_node("scale", "eltwise/unary", {in(x), out(y)}, grid_1d(elementwise_invocations(g, x.numel()), 256),
                     {uint32_t(-1), uint32_t(elementwise_blocks(g, x.numel()))});
  n.set_push(UnaryPush{uint32_t(x.numel()), alpha, beta});
  read_as_texels(g, n, {0});
  g.dispatch(std::move(n));
  g.record("scale", {x}, {y}, [alpha](const GradList& gy) -> GradList { return {scale(gy[0], alpha)}; });
  return y;
}

Tensor activate(Tensor x, Activation act, float alpha) {
  const char* name = activation_name(act);
  Graph& g = graph_of(name, {x});
  require_f32(name, x);
  if (act == Activation::None) return x;
  Tensor y = g.temporary(name, x.shape());
  Node n = make_node(name, "eltwise/unary", {in(x), out(y)}, grid_1d(elementwise_invocations(g, x.numel()), 256),
                     {uint32_t(act), uint32_t(elementwise_blocks(g, x.numel()))});
  n.set_push(UnaryPush{uint32_t(x.numel()), alpha, 0.0f});
  read_as_texels(g, n, {0});
  g.dispatch(std::move(n));
  g.record(name, {x}, {y}, [x, y, act, alpha](const GradList& gy) -> GradList {
    return {activation_backward(gy[0], x, y, act, alpha)};
  });
  return y;
}

Tensor activation_backward(Tensor grad_y, Tensor x, Tensor y, Activation act, float alpha) {
  std::string name = std::string(activation_name(act)) + "_backward";
  Graph& g = graph_of(name.c_str(), {grad_y, x, y});
  Tensor gx = g.temporary(name, x.shape());
  Node n = make_node(name, "eltwise/unary_backward", {in(grad_y), in(x), in(y), out(gx)},
                     grid_1d(elementwise_invocations(g, x.numel()), 256),
                     {uint32_t(act), uint32_t(elementwise_blocks(g, x.numel()))});
  n.set_push(UnaryPush{uint32_t(x.numel()), alpha, 0.0f});
  read_as_texels(g, n, {0, 1, 2});
  g.dispatch(std::move(n));
  // Second derivatives are not provided: the backward of a backward is not needed by any trainer here.
  return gx;
}

Tensor expand(Tensor x, const Shape& shape) {
  Graph& g = graph_of("expand", {x});
  Shape target = broadcast_shapes("expand", x.shape(), shape);
  if (target != shape) fail("expand: '{}' of shape {} does not broadcast to {}", x.name(), shape_str(x.shape()), shape_str(shape));
  if (x.shape() == shape) return x;
  Tensor y = g.temporary("expand", shape);
  const bool scalar = x.numel() == 1, blocks = scalar && elementwise_blocks(g, y.numel());
  Node n = make_node("expand", "eltwise/expand", {in(x), out(y)},
                     grid_1d(blocks ? elementwise_invocations(g, y.numel()) : y.numel(), 256),
                     {scalar ? 1u : 0u, blocks ? 1u : 0u});
  n.set_push(broadcast_push("expand", x.shape(), x.shape(), shape));
  g.dispatch(std::move(n));
  g.record("expand", {x}, {y}, [x](const GradList& gy) -> GradList { return {sum_to(gy[0], x.shape())}; });
  return y;
}

}  // namespace vkp
