#include "layers/ops/shape.h"

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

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

}  // namespace vkp
