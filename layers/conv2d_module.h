#pragma once
// nn.Conv2d: weight [out, in / groups, KH, KW], optional bias [out], named "<name>.weight" / "<name>.bias" as in
// PyTorch state dicts. The default initialization is torchvision's for ResNet and VGG convolutions.
#include <optional>
#include <string>

#include "layers/ops/conv.h"
#include "layers/ops/eltwise.h"
#include "runtime/graph.h"

namespace vkp {

class Conv2d {
 public:
  // `weight_init` defaults to kaiming_normal_fan_out(out_channels, kernel_size, kernel_size); the bias starts at
  // zero (torchvision's nn.init.constant_(m.bias, 0)).
  Conv2d(Graph& g, const std::string& name, int64_t in_channels, int64_t out_channels, int kernel_size,
         Conv2dOptions options = {}, bool bias = true, std::optional<Init> weight_init = std::nullopt);
  // act(conv(x, W) + b + residual), bias and activation fused into the convolution (see conv2d).
  Tensor operator()(Tensor x, Activation act = Activation::None, Tensor residual = Tensor()) const;

  // kaiming_normal_(mode = "fan_out", nonlinearity = "relu"): N(0, sqrt(2 / (out * KH * KW))).
  static Init kaiming_normal_fan_out(int64_t out_channels, int64_t kernel_h, int64_t kernel_w);

  Tensor weight, bias;
  Conv2dOptions options;
};

}  // namespace vkp
