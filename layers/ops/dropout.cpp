#include "layers/ops/dropout.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "layers/ops/op_support.h"
#include "runtime/distributed.h"

namespace vkp {

using namespace ops;

namespace {

struct DropoutPush {
  uint32_t count;
  uint32_t seed_lo, seed_hi;
  uint32_t salt;
  uint32_t threshold;
  float scale;
};

// Forward and backward are the same kernel (y = mask * scale * x), applied to x and to the output gradient.
Tensor apply_mask(const char* op, Tensor x, Tensor step, const DropoutPush& push) {
  Graph& g = x.graph();
  Tensor y = g.temporary(op, x.shape());
  Node n = make_node(op, "dropout/dropout", {in(x), in(step), out(y)}, grid_1d(x.numel(), 256));
  n.set_push(push);
  g.dispatch(std::move(n));
  return y;
}

}  // namespace

Tensor dropout(Tensor x, float p) {
  Graph& g = graph_of("dropout", {x});
  require_f32("dropout", x);
  if (!(p >= 0.0f && p < 1.0f))
    fail("dropout: p = {} for '{}' of shape {} must be in [0, 1)", p, x.name(), shape_str(x.shape()));
  if (!g.training || p == 0.0f) return x;
  if (uint64_t(x.numel()) > std::numeric_limits<uint32_t>::max())
    fail("dropout: '{}' of shape {} has more elements than 32-bit indexing allows", x.name(), shape_str(x.shape()));

  // Earlier dropouts of this graph: the salt gives each op its own mask even on same-shaped inputs, and does not
  // depend on unrelated ops, so rebuilding the same model reproduces the same masks.
  uint32_t salt = uint32_t(std::count_if(g.nodes().begin(), g.nodes().end(),
                                         [](const Node& n) { return n.op == "dropout"; }));
  DropoutPush push;
  push.count = uint32_t(x.numel());
  // Each rank of a data-parallel job draws its own masks, as it draws its own samples (rank 0 the single process's).
  const uint64_t seed = g.seed ^ (uint64_t(World::get().rank()) * 0x9e3779b97f4a7c15ull);
  push.seed_lo = uint32_t(seed);
  push.seed_hi = uint32_t(seed >> 32);
  push.salt = salt;
  push.threshold = uint32_t(std::min(std::ldexp(double(p), 32), 4294967295.0));
  push.scale = float(1.0 / (1.0 - double(p)));

  Tensor step = g.step_counter();
  Tensor y = apply_mask("dropout", x, step, push);
  g.record("dropout", {x}, {y}, [step, push](const GradList& gy) -> GradList {
    return {apply_mask("dropout_backward", gy[0], step, push)};
  });
  return y;
}

}  // namespace vkp
