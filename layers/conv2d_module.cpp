#include "layers/conv2d_module.h"

#include <cmath>

#include "runtime/error.h"

namespace vkp {

Conv2d::Conv2d(Graph& g, const std::string& name, int64_t in_channels, int64_t out_channels, int kernel_size,
               Conv2dOptions options_, bool with_bias, std::optional<Init> weight_init)
    : options(options_) {
  if (options.groups <= 0 || in_channels % options.groups != 0 || out_channels % options.groups != 0)
    fail("Conv2d '{}': {} input and {} output channels do not split into {} groups", name, in_channels, out_channels,
         options.groups);
  Init init = weight_init ? *weight_init : kaiming_normal_fan_out(out_channels, kernel_size, kernel_size);
  weight = g.parameter(name + ".weight", {out_channels, in_channels / options.groups, kernel_size, kernel_size}, init);
  if (with_bias) bias = g.parameter(name + ".bias", {out_channels}, Init::zeros());
}

Tensor Conv2d::operator()(Tensor x, Activation act, Tensor residual) const {
  return conv2d(x, weight, bias, options, act, residual);
}

Init Conv2d::kaiming_normal_fan_out(int64_t out_channels, int64_t kernel_h, int64_t kernel_w) {
  return Init::normal(0.0, std::sqrt(2.0 / double(out_channels * kernel_h * kernel_w)));
}

}  // namespace vkp
