#include "layers/linear.h"

#include <algorithm>

#include "layers/ops/matmul.h"
#include "layers/ops/shape.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/memory.h"

namespace vkp {

Linear::Linear(Graph& g, const std::string& name, int64_t in_features, int64_t out_features, bool with_bias) {
  weight = g.parameter(name + ".weight", {out_features, in_features}, Init::fan_in_uniform(in_features));
  if (with_bias) bias = g.parameter(name + ".bias", {out_features}, Init::fan_in_uniform(in_features));
}

Tensor Linear::operator()(Tensor x, Activation act, Tensor residual) const {
  return linear_in_row_blocks(x, weight, bias, act, max_block_bytes, residual);
}

Tensor linear_in_row_blocks(Tensor x, Tensor weight, Tensor bias, Activation act, uint64_t max_block_bytes,
                            Tensor residual) {
  if (!weight.valid() || weight.rank() != 2) fail("linear: weight must be a valid [out, in] tensor");
  Graph& g = weight.graph();
  uint64_t limit = max_block_bytes ? max_block_bytes : g.device().profile().max_storage_buffer_range;
  const uint64_t row_bytes = uint64_t(weight.dim(1)) * 4;
  if (uint64_t(weight.numel()) * 4 <= limit) return linear(x, weight, bias, act, residual);
  if (g.info(weight).role != TensorRole::Parameter)
    fail("linear: weight '{}' needs {:.1f} MiB in one binding (limit {} MiB) and is not a parameter, which alone "
         "can be split into row blocks",
         weight.name(), weight.numel() * 4 / 1048576.0, limit >> 20);
  // Blocks of equal size; block offsets (of the weight and of the bias) must be multiples of the device's storage
  // offset alignment, so the rows of a block are a multiple of alignment / 4, and of 8 (the GEMM's column step)
  // where the limit allows.
  const int64_t out = weight.dim(0);
  const int64_t step = int64_t(storage_alignment(g.device()) / 4);
  const int64_t max_rows = int64_t(limit / row_bytes) / step * step;
  if (max_rows < 1)
    fail("linear: {} rows of weight '{}' ({} bytes each; the device's offset alignment) exceed the {} byte block",
         step, weight.name(), row_bytes, limit);
  const int64_t blocks = (out + max_rows - 1) / max_rows;
  int64_t rows = (out + blocks - 1) / blocks;
  rows = (rows + step - 1) / step * step;
  if (rows % 8 && (rows + 7) / 8 * 8 <= max_rows) rows = (rows + 7) / 8 * 8;
  std::vector<Tensor> parts;
  for (int64_t r = 0; r < out; r += rows) {
    int64_t n = std::min(rows, out - r);
    Tensor b;
    if (bias.valid())
      b = g.info(bias).role == TensorRole::Parameter ? g.parameter_rows(bias, r, n) : slice(bias, 0, r, r + n);
    parts.push_back(linear(x, g.parameter_rows(weight, r, n), b, residual.valid() ? Activation::None : act));
  }
  Tensor y = concat(parts, parts[0].rank() - 1);
  return residual.valid() ? activate(add(y, residual), act) : y;
}

}  // namespace vkp
