#include "layers/ops/correlation.h"

#include <limits>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

// Must match the push block in shaders/correlation/correlation.glsl.
struct CorrelationPush {
  uint32_t items, channels, height, width, displacement;
};

constexpr uint64_t kMaxU32 = std::numeric_limits<uint32_t>::max();

void require_u32_count(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > kMaxU32)
    fail("{}: '{}' of shape {} has more elements than 32-bit indexing allows", op, t.name(), shape_str(t.shape()));
}

}  // namespace

Tensor correlation(Tensor a, Tensor b, int64_t max_displacement) {
  const char* op = "correlation";
  Graph& g = graph_of(op, {a, b});
  if (!a.valid() || !b.valid()) fail("{}: both feature maps must be valid tensors", op);
  require_f32(op, a);
  require_f32(op, b);
  if (a.rank() != 4) fail("{}: '{}' must be [N, C, H, W], has shape {}", op, a.name(), shape_str(a.shape()));
  if (b.rank() != 4) fail("{}: '{}' must be [N, C, H, W], has shape {}", op, b.name(), shape_str(b.shape()));
  const Shape s = a.shape();
  if (b.shape() != s)
    fail("{}: '{}' of shape {} and '{}' of shape {} must have the same shape", op, a.name(), shape_str(s), b.name(),
         shape_str(b.shape()));
  if (max_displacement < 0)
    fail("{}: max_displacement {} for '{}' and '{}' must be >= 0", op, max_displacement, a.name(), b.name());
  require_u32_count(op, a);
  // The output count, checked before the shape is formed (a huge displacement would overflow int64).
  const double taps = double(2 * max_displacement + 1) * double(2 * max_displacement + 1);
  if (taps * double(s[0]) * double(s[2]) * double(s[3]) > double(kMaxU32))
    fail("{}: max_displacement {} for '{}' of shape {} gives more outputs than 32-bit indexing allows", op,
         max_displacement, a.name(), shape_str(s));
  const int64_t k = (2 * max_displacement + 1) * (2 * max_displacement + 1);
  CorrelationPush p{uint32_t(s[0]), uint32_t(s[1]), uint32_t(s[2]), uint32_t(s[3]), uint32_t(max_displacement)};
  Tensor y = g.temporary(op, {s[0], k, s[2], s[3]});
  Node n = make_node(op, "correlation/correlation", {in(a), in(b), out(y)}, grid_1d(y.numel(), 256));
  n.set_push(p);
  g.dispatch(std::move(n));
  // Each input's gradient gathers gy times the other input: a reads b at +displacement, b reads a at -displacement.
  g.record(op, {a, b}, {y}, [s, p, a, b](const GradList& gy) -> GradList {
    Graph& g = a.graph();
    auto gather = [&](const char* name, const char* kernel, const Tensor& other) {
      Tensor gx = g.temporary(name, s);
      Node n = make_node(name, kernel, {in(gy[0]), in(other), out(gx)}, grid_1d(gx.numel(), 256));
      n.set_push(p);
      g.dispatch(std::move(n));
      return gx;
    };
    Tensor ga, gb;
    if (a.requires_grad()) ga = gather("correlation_backward_first", "correlation/correlation_backward_first", b);
    if (b.requires_grad()) gb = gather("correlation_backward_second", "correlation/correlation_backward_second", a);
    return {ga, gb};
  });
  return y;
}

}  // namespace vkp
