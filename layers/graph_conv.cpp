#include "layers/graph_conv.h"

#include "runtime/error.h"

namespace vkp {

GraphPolyConv::GraphPolyConv(Graph& g, const std::string& name, int64_t in_channels, int64_t out_channels, int order_,
                             GraphPolynomial kind_, bool with_bias)
    : order(order_), kind(kind_) {
  if (order < 0) fail("GraphPolyConv '{}': order must be at least 0, is {}", name, order);
  if (in_channels < 1 || out_channels < 1)
    fail("GraphPolyConv '{}': channels must be positive, are {} -> {}", name, in_channels, out_channels);
  Init init = Init::fan_in_uniform((order + 1) * in_channels);
  weight = g.parameter(name + ".weight", {order + 1, in_channels, out_channels}, init);
  if (with_bias) bias = g.parameter(name + ".bias", {out_channels}, init);
}

Tensor GraphPolyConv::operator()(Tensor lt, Tensor x) const { return graph_poly_conv(lt, x, weight, bias, kind); }

Tensor GraphPolyConv::feature_laplacian(Tensor features, float eps, float lambda_max) {
  return rescaled_normalized_laplacian(cosine_adjacency(features, eps), lambda_max);
}

}  // namespace vkp
