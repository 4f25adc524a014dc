#include "layers/distillation.h"

#include "layers/ops/conv.h"
#include "layers/ops/pool.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

Tensor self_attention_distillation(Tensor x, Tensor weight, Tensor bias, const DistillationOptions& o) {
  const char* op = "self_attention_distillation";
  if (!x.valid() || !weight.valid()) fail("{}: the tokens and the weight must be valid tensors", op);
  if (x.rank() != 3) fail("{}: tokens '{}' must be [B, T, C], has shape {}", op, x.name(), shape_str(x.shape()));
  if (weight.rank() != 3 || weight.dim(2) != 3 || weight.dim(1) != x.dim(2))
    fail("{}: weight '{}' {} must be [C_out, {}, 3] for tokens '{}' {}", op, weight.name(), shape_str(weight.shape()),
         x.dim(2), x.name(), shape_str(x.shape()));
  int64_t batch = x.dim(0), tokens = x.dim(1), c_out = weight.dim(0);
  // Conv1d over T as conv2d over [B, C, 1, T] (ReLU fused), then the pooling over the same axis.
  Tensor xt = reshape(transpose(x, 1, 2), {batch, x.dim(2), 1, tokens});
  Tensor w = reshape(weight, {c_out, weight.dim(1), 1, 3});
  Tensor y = conv2d(xt, w, bias, {1, 1, 0, 1, 1, 1, 1}, Activation::ReLU);
  y = avg_pool2d(y, {1, o.pool_kernel}, {1, o.pool_stride}, {0, o.pool_padding}, true, o.ceil_mode);
  return transpose(reshape(y, {batch, c_out, y.dim(3)}), 1, 2);
}

SelfAttentionDistillation::SelfAttentionDistillation(Graph& g, const std::string& name, int64_t channels,
                                                     DistillationOptions options_, int64_t out_channels)
    : options(options_) {
  if (channels < 1) fail("SelfAttentionDistillation '{}': channels must be positive, is {}", name, channels);
  if (out_channels < 0) out_channels = channels;
  Init init = Init::fan_in_uniform(3 * channels);
  weight = g.parameter(name + ".conv.weight", {out_channels, channels, 3}, init);
  bias = g.parameter(name + ".conv.bias", {out_channels}, init);
}

Tensor SelfAttentionDistillation::operator()(Tensor x) const {
  return self_attention_distillation(x, weight, bias, options);
}

}  // namespace vkp
