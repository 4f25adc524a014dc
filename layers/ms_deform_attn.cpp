#include "layers/ms_deform_attn.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "layers/ops/eltwise.h"
#include "layers/ops/matmul.h"
#include "layers/ops/shape.h"
#include "layers/ops/softmax.h"
#include "runtime/error.h"

namespace vkp {

namespace {

void check_config(const std::string& where, const MSDeformAttnConfig& c) {
  if (c.d_model <= 0 || c.n_heads <= 0 || c.d_model % c.n_heads != 0)
    fail("{}: d_model {} must be a positive multiple of n_heads {}", where, c.d_model, c.n_heads);
  if (c.n_levels <= 0 || c.n_points <= 0)
    fail("{}: n_levels {} and n_points {} must be positive", where, c.n_levels, c.n_points);
}

void check_linear(const char* what, const Tensor& weight, const Tensor& bias, int64_t out_features,
                  int64_t in_features) {
  if (!weight.valid() || weight.shape() != Shape{out_features, in_features})
    fail("MSDeformAttn: {}.weight{} has shape {}, expected [{}, {}]", what,
         weight.valid() ? " '" + weight.name() + "'" : "", weight.valid() ? shape_str(weight.shape()) : "(invalid)",
         out_features, in_features);
  if (bias.valid() && bias.shape() != Shape{out_features})
    fail("MSDeformAttn: {}.bias '{}' has shape {}, expected [{}]", what, bias.name(), shape_str(bias.shape()),
         out_features);
}

}  // namespace

std::vector<float> MSDeformAttn::polar_grid_bias(int64_t heads, int64_t levels, int64_t points) {
  std::vector<float> bias;
  for (int64_t m = 0; m < heads; ++m) {
    double theta = double(m) * (2.0 * std::numbers::pi / double(heads));
    double x = std::cos(theta), y = std::sin(theta), norm = std::max(std::abs(x), std::abs(y));
    for (int64_t l = 0; l < levels; ++l)
      for (int64_t p = 0; p < points; ++p) {
        bias.push_back(float(x / norm * double(p + 1)));
        bias.push_back(float(y / norm * double(p + 1)));
      }
  }
  return bias;
}

MSDeformAttn::MSDeformAttn(Graph& g, const std::string& name, MSDeformAttnConfig c) : config(c) {
  check_config("MSDeformAttn '" + name + "'", c);
  int64_t samples = c.n_heads * c.n_levels * c.n_points, dm = c.d_model;
  double xavier = std::sqrt(6.0 / double(dm + dm));
  MSDeformAttnWeights& w = weights;
  w.sampling_offsets_weight = g.parameter(name + ".sampling_offsets.weight", {samples * 2, dm}, Init::zeros());
  w.sampling_offsets_bias = g.parameter(name + ".sampling_offsets.bias", {samples * 2},
                                        Init::from(polar_grid_bias(c.n_heads, c.n_levels, c.n_points)));
  w.attention_weights_weight = g.parameter(name + ".attention_weights.weight", {samples, dm}, Init::zeros());
  w.attention_weights_bias = g.parameter(name + ".attention_weights.bias", {samples}, Init::zeros());
  w.value_proj_weight = g.parameter(name + ".value_proj.weight", {dm, dm}, Init::uniform(-xavier, xavier));
  w.value_proj_bias = g.parameter(name + ".value_proj.bias", {dm}, Init::zeros());
  w.output_proj_weight = g.parameter(name + ".output_proj.weight", {dm, dm}, Init::uniform(-xavier, xavier));
  w.output_proj_bias = g.parameter(name + ".output_proj.bias", {dm}, Init::zeros());
}

MSDeformAttn::MSDeformAttn(MSDeformAttnConfig c, MSDeformAttnWeights w) : config(c), weights(w) {
  check_config("MSDeformAttn", c);
  int64_t samples = c.n_heads * c.n_levels * c.n_points, dm = c.d_model;
  check_linear("sampling_offsets", w.sampling_offsets_weight, w.sampling_offsets_bias, samples * 2, dm);
  check_linear("attention_weights", w.attention_weights_weight, w.attention_weights_bias, samples, dm);
  check_linear("value_proj", w.value_proj_weight, w.value_proj_bias, dm, dm);
  check_linear("output_proj", w.output_proj_weight, w.output_proj_bias, dm, dm);
}

Tensor MSDeformAttn::operator()(Tensor query, Tensor reference_points, Tensor input_flatten,
                                const std::vector<SpatialShape>& spatial_shapes, Tensor input_padding_mask) const {
  const char* op = "MSDeformAttn";
  if (!query.valid() || !reference_points.valid() || !input_flatten.valid())
    fail("{}: query, reference_points and input_flatten must all be valid", op);
  const int64_t dm = config.d_model, heads = config.n_heads, levels = config.n_levels, points = config.n_points;
  const Shape qs = query.shape(), rs = reference_points.shape(), is = input_flatten.shape();
  if (qs.size() != 3 || qs[2] != dm)
    fail("{}: query '{}' has shape {}, expected [N, Lq, C] with C = {}", op, query.name(), shape_str(qs), dm);
  const int64_t batch = qs[0], lq = qs[1];
  if (is.size() != 3 || is[0] != batch || is[2] != dm)
    fail("{}: input_flatten '{}' has shape {}, expected [N, S, C] = [{}, S, {}] (query {})", op, input_flatten.name(),
         shape_str(is), batch, dm, shape_str(qs));
  const int64_t spatial = is[1];
  if (int64_t(spatial_shapes.size()) != levels)
    fail("{}: {} spatial shapes given, the module has n_levels = {}", op, spatial_shapes.size(), levels);
  if (total_spatial_size(spatial_shapes) != spatial)
    fail("{}: input_flatten '{}' has S = {}, but the spatial shapes sum to {}", op, input_flatten.name(), spatial,
         total_spatial_size(spatial_shapes));
  if (rs.size() != 4 || rs[0] != batch || rs[1] != lq || rs[2] != levels || (rs[3] != 2 && rs[3] != 4))
    fail("{}: reference_points '{}' has shape {}, expected [N, Lq, L, 2] or [N, Lq, L, 4] = [{}, {}, {}, 2 or 4]", op,
         reference_points.name(), shape_str(rs), batch, lq, levels);
  const MSDeformAttnWeights& w = weights;

  Tensor value = linear(input_flatten, w.value_proj_weight, w.value_proj_bias);
  if (input_padding_mask.valid()) {
    if (input_padding_mask.shape() != Shape{batch, spatial})
      fail("{}: input_padding_mask '{}' has shape {}, expected [N, S] = [{}, {}]", op, input_padding_mask.name(),
           shape_str(input_padding_mask.shape()), batch, spatial);
    value = mul(value, reshape(input_padding_mask, {batch, spatial, 1}));
  }
  value = reshape(value, {batch, spatial, heads, dm / heads});

  Tensor offsets =
      reshape(linear(query, w.sampling_offsets_weight, w.sampling_offsets_bias), {batch, lq, heads, levels, points, 2});
  Tensor logits =
      reshape(linear(query, w.attention_weights_weight, w.attention_weights_bias), {batch, lq, heads, levels * points});
  Tensor attention = reshape(softmax(logits), {batch, lq, heads, levels, points});

  Tensor locations;
  if (rs[3] == 2) {
    std::vector<float> normalizer;  // (W_l, H_l): offsets are in pixels of their level
    for (const SpatialShape& s : spatial_shapes) normalizer.insert(normalizer.end(), {float(s.w), float(s.h)});
    Tensor norm = query.graph().constant("MSDeformAttn.offset_normalizer", {levels, 1, 2}, normalizer);
    locations = add(reshape(reference_points, {batch, lq, 1, levels, 1, 2}), div(offsets, norm));
  } else {
    Tensor center = reshape(slice(reference_points, 3, 0, 2), {batch, lq, 1, levels, 1, 2});
    Tensor size = reshape(slice(reference_points, 3, 2, 4), {batch, lq, 1, levels, 1, 2});
    locations = add(center, mul(offsets, scale(size, float(0.5 / double(points)))));
  }
  Tensor sampled = ms_deform_attn_core(value, spatial_shapes, locations, attention, {config.value_grad});
  return linear(sampled, w.output_proj_weight, w.output_proj_bias);
}

}  // namespace vkp
