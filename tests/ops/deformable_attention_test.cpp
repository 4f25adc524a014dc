// Multi-scale deformable attention (the sampling core and the MSDeformAttn module) through the op harness, both
// value-gradient forms, plus what the harness does not check: locations exactly on borders, the deterministic
// form's bit-identical replays, buckets longer than a loop block, the module's initialization, argument errors.
#include "layers/ops/deformable_attention.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>

#include "layers/ms_deform_attn.h"
#include "op_harness.h"
#include "reference/deformable_ref.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

std::vector<SpatialShape> to_shapes(const ref::Levels& levels) {
  std::vector<SpatialShape> s;
  for (auto [h, w] : levels) s.push_back({h, w});
  return s;
}

ref::DeformDims dims_of(int64_t batch, const ref::Levels& levels, int64_t heads, int64_t dim, int64_t queries,
                        int64_t points) {
  int64_t spatial = 0;
  for (auto [h, w] : levels) spatial += h * w;
  return {batch, spatial, heads, dim, queries, int64_t(levels.size()), points};
}

// Sampling locations at pixel coordinates k + f, k an integer in [-2, size] and f in [0.15, 0.85]: inside the
// map, partly off it (between -1 and 0 or size - 1 and size) and wholly off it, never within 0.15 pixel of
// the bilinear kinks at integer coordinates, so central differences see a smooth function.
void locations_away_from_kinks(std::vector<float>& v, const ref::DeformDims& s, const ref::Levels& levels) {
  for (size_t i = 0; i < v.size(); ++i) {
    int64_t l = int64_t(i / 2 / size_t(s.points)) % s.levels;
    double size = double(i % 2 == 0 ? levels[size_t(l)].second : levels[size_t(l)].first);
    double u = (double(v[i]) + 1.0) / 2.0 * (size + 3.0) - 2.0;  // [-2, size + 1)
    double k = std::floor(u), f = 0.15 + 0.7 * (u - k);
    v[i] = float((k + f + 0.5) / size);
  }
}

OpCase core_case(const std::string& label, int64_t batch, const ref::Levels& levels, int64_t heads, int64_t dim,
                 int64_t queries, int64_t points, DeformValueGrad path) {
  ref::DeformDims s = dims_of(batch, levels, heads, dim, queries, points);
  OpCase c;
  c.name = std::string("ms_deform_attn/") + label + (path == DeformValueGrad::Atomic ? "_atomic" : "_deterministic");
  c.input_shapes = {{batch, s.spatial, heads, dim},
                    {batch, queries, heads, s.levels, points, 2},
                    {batch, queries, heads, s.levels, points}};
  c.adjust_input = [=](int index, std::vector<float>& v) {
    if (index == 1) locations_away_from_kinks(v, s, levels);
  };
  c.build = [=](Graph&, const std::vector<Tensor>& x) {
    return ms_deform_attn_core(x[0], to_shapes(levels), x[1], x[2], {path});
  };
  c.reference = [=](const std::vector<Values>& x) { return ref::ms_deform_attn(x[0], levels, x[1], x[2], s); };
  c.fd_step = 1e-5;
  return c;
}

// Locations exactly on the borders and kinks: 0 and 1 (the outer pixel edges), pixel coordinate -1 and size
// (where the sample reaches 0), integers (corner weights 0 and 1), and beyond. Forward only: the function has
// kinks there.
OpCase border_case() {
  ref::Levels levels = {{5, 7}, {3, 2}};
  ref::DeformDims s = dims_of(1, levels, 2, 5, 6, 4);
  OpCase c = core_case("borders_b1_l5x7_3x2_m2_d5_q6_p4", 1, levels, 2, 5, 6, 4, DeformValueGrad::Deterministic);
  c.name = "ms_deform_attn/borders_b1_l5x7_3x2_m2_d5_q6_p4";
  c.check_grad = false;
  c.adjust_input = [=](int index, std::vector<float>& v) {
    if (index != 1) return;
    for (size_t i = 0; i < v.size(); ++i) {
      int64_t l = int64_t(i / 2 / size_t(s.points)) % s.levels;
      double size = double(i % 2 == 0 ? levels[size_t(l)].second : levels[size_t(l)].first);
      const double pixel[] = {-1.0, -0.5, 0.0, 1.0, size - 1.0, size - 0.5, size, size + 0.5, -3.0, 2.0};
      v[i] = float((pixel[(i * 7 + i / 5) % 10] + 0.5) / size);
    }
  };
  return c;
}

// The module: inputs query, reference points, input_flatten, then the eight parameters in MSDeformAttnWeights
// order, then the keep mask (no gradient) when `masked`.
OpCase module_case(const std::string& label, int64_t batch, int64_t lq, const ref::Levels& levels, int64_t d_model,
                   int64_t heads, int64_t points, int64_t ref_dim, bool masked) {
  int64_t L = int64_t(levels.size()), spatial = 0, samples = heads * L * points;
  for (auto [h, w] : levels) spatial += h * w;
  OpCase c;
  c.name = "ms_deform_attn_module/" + label;
  c.input_shapes = {{batch, lq, d_model},
                    {batch, lq, L, ref_dim},
                    {batch, spatial, d_model},
                    {samples * 2, d_model},
                    {samples * 2},
                    {samples, d_model},
                    {samples},
                    {d_model, d_model},
                    {d_model},
                    {d_model, d_model},
                    {d_model}};
  if (masked) {
    c.input_shapes.push_back({batch, spatial});
    c.no_grad.push_back(11);
  }
  c.adjust_input = [=](int index, std::vector<float>& v) {
    if (index == 1)  // reference points (and box sizes) in [0.2, 0.8]
      for (float& x : v) x = 0.5f + 0.3f * x;
    if (index == 3)  // offsets of a few pixels
      for (float& x : v) x *= 0.3f;
    if (index == 11)  // every third position padded
      for (size_t i = 0; i < v.size(); ++i) v[i] = i % 3 == 1 ? 0.0f : 1.0f;
  };
  MSDeformAttnConfig config{d_model, L, heads, points, DeformValueGrad::Auto};
  c.build = [=](Graph&, const std::vector<Tensor>& x) {
    MSDeformAttnWeights w{x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10]};
    MSDeformAttn attn(config, w);
    return attn(x[0], x[1], x[2], to_shapes(levels), masked ? x[11] : Tensor());
  };
  c.reference = [=](const std::vector<Values>& x) {
    ref::MSDeformAttnRefWeights w{x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10]};
    return ref::ms_deform_attn_module(x[0], x[1], ref_dim, x[2], masked ? &x[11] : nullptr, levels, w, batch, lq,
                                      d_model, heads, points);
  };
  c.fd_step = 1e-5;
  return c;
}

VKPOSE_OP_CASES(deformable_attention) {
  using P = DeformValueGrad;
  std::vector<OpCase> cases;
  for (P path : {P::Deterministic, P::Atomic}) {
    // The odd shape: levels 5x7 and 3x2, 3 heads, D 5 (scalar row loads), 3 points, 4 queries.
    cases.push_back(core_case("b2_l5x7_3x2_m3_d5_q4_p3", 2, {{5, 7}, {3, 2}}, 3, 5, 4, 3, path));
    // D 8 (u64vec4 row loads where the device has shaderInt64), three levels down to 1x1, batch 1.
    cases.push_back(core_case("b1_l4x3_2x2_1x1_m2_d8_q5_p2", 1, {{4, 3}, {2, 2}, {1, 1}}, 2, 8, 5, 2, path));
  }
  // D 4: vec4 row loads (the int64 variants need D % 8 == 0).
  cases.push_back(core_case("b1_l3x3_m2_d4_q3_p2", 1, {{3, 3}}, 2, 4, 3, 2, P::Atomic));
  cases.push_back(core_case("b1_l1x1_m1_d1_q1_p1", 1, {{1, 1}}, 1, 1, 1, 1, P::Deterministic));
  // Its one location wholly off the 1x1 map would make everything zero: pixel coordinates k + f with k -1 or 0
  // instead, partly on the map, f in [0.15, 0.85] as above.
  cases.back().adjust_input = [](int index, std::vector<float>& v) {
    if (index != 1) return;
    for (float& x : v) {
      double u = double(x), k = std::floor(u), f = 0.15 + 0.7 * (u - k);  // u in [-1, 1): k is -1 or 0
      x = float(k + f + 0.5);
    }
  };
  cases.push_back(border_case());
  cases.push_back(module_case("ref2d_b2_q3_l3x4_2x3_c6_m2_p2", 2, 3, {{3, 4}, {2, 3}}, 6, 2, 2, 2, false));
  cases.push_back(module_case("box_b2_q3_l3x4_2x3_c6_m2_p2", 2, 3, {{3, 4}, {2, 3}}, 6, 2, 2, 4, false));
  cases.push_back(module_case("ref2d_masked_b1_q2_l3x4_2x3_c8_m2_p3", 1, 2, {{3, 4}, {2, 3}}, 8, 2, 3, 2, true));
  return cases;
}

TEST(DeformableAttention, ValueGradResolvesPerDevice) {
  DeviceProfile p;
  p.float32_atomic_add = false;
  for (DeformValueGrad asked : {DeformValueGrad::Auto, DeformValueGrad::Atomic, DeformValueGrad::Deterministic})
    EXPECT_EQ(resolve_value_grad(p, asked), DeformValueGrad::Deterministic);
  p.float32_atomic_add = true;
  EXPECT_EQ(resolve_value_grad(p, DeformValueGrad::Atomic), DeformValueGrad::Atomic);
  EXPECT_EQ(resolve_value_grad(p, DeformValueGrad::Deterministic), DeformValueGrad::Deterministic);
  p.kernel_profile = KernelProfile::Cpu;
  EXPECT_EQ(resolve_value_grad(p, DeformValueGrad::Auto), DeformValueGrad::Deterministic);
  p.kernel_profile = KernelProfile::Gpu;
  EXPECT_EQ(resolve_value_grad(p, DeformValueGrad::Auto), DeformValueGrad::Atomic);
}

struct Gradients {
  std::vector<float> value, locations, weights;
};

// Gradients of sum(out * w) from a compiled step replayed `runs` times (the last run's), for many queries on
// small maps so that each value row collects dozens of contributions.
Gradients crowded_gradients(DeformValueGrad path, int runs) {
  ref::Levels levels = {{3, 2}, {2, 2}};
  const int64_t batch = 2, heads = 2, dim = 8, queries = 48, points = 4;
  ref::DeformDims s = dims_of(batch, levels, heads, dim, queries, points);
  Graph g(device(), Graph::Mode::Capture);
  std::vector<float> locations = random_floats(size_t(batch * queries * heads * 2 * points * 2), 11);
  locations_away_from_kinks(locations, s, levels);
  Tensor value = g.constant("value", {batch, s.spatial, heads, dim},
                            random_floats(size_t(batch * s.spatial * heads * dim), 12), true);
  Tensor loc = g.constant("locations", {batch, queries, heads, 2, points, 2}, locations, true);
  Tensor weights = g.constant("weights", {batch, queries, heads, 2, points},
                              random_floats(size_t(batch * queries * heads * 2 * points), 13), true);
  Tensor out = ms_deform_attn_core(value, to_shapes(levels), loc, weights, {path});
  g.backward_from(out, g.constant("seed", out.shape(), random_floats(size_t(out.numel()), 14)));
  Tensor gv = g.grad(value), gl = g.grad(loc), gw = g.grad(weights);
  for (Tensor t : {gv, gl, gw}) g.retain(t);
  CompiledStep step = g.compile();
  for (int r = 0; r < runs; ++r) step.run();
  return {step.read(gv), step.read(gl), step.read(gw)};
}

bool bit_identical(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

TEST(DeformableAttention, DeterministicGradientsAreBitIdenticalAcrossRuns) {
  Gradients first = crowded_gradients(DeformValueGrad::Deterministic, 1);
  Gradients again = crowded_gradients(DeformValueGrad::Deterministic, 3);  // a fresh step, replayed
  EXPECT_TRUE(bit_identical(first.value, again.value));
  EXPECT_TRUE(bit_identical(first.locations, again.locations));
  EXPECT_TRUE(bit_identical(first.weights, again.weights));
  // The atomic form sums the same terms in another order.
  Gradients atomic = crowded_gradients(DeformValueGrad::Atomic, 1);
  ASSERT_EQ(atomic.value.size(), first.value.size());
  for (size_t i = 0; i < first.value.size(); ++i)
    EXPECT_NEAR(atomic.value[i], first.value[i], 1e-5 * (1.0 + std::abs(first.value[i]))) << "element " << i;
}

// 4,200 queries x 4 points on a 1x1 map, all in one bucket: more than a loop block (16,384) of samples.
TEST(DeformableAttention, LongBucketValueGradientMatchesFiniteDifferences) {
  ref::Levels levels = {{1, 1}};
  const int64_t queries = 4200, points = 4, dim = 4;
  ref::DeformDims s = dims_of(1, levels, 1, dim, queries, points);
  std::vector<float> locations(size_t(queries * points * 2));
  // Pixel coordinates in (0.05, 0.45): every sample's top-left corner is the map's only position.
  for (size_t i = 0; i < locations.size(); ++i) locations[i] = float(0.55 + 0.4 * double((i * 37) % 101) / 101.0);
  std::vector<float> value = random_floats(size_t(dim), 21), weights = random_floats(size_t(queries * points), 22);
  std::vector<float> seed = random_floats(size_t(queries * dim), 23);
  Graph g(device(), Graph::Mode::Eager);
  Tensor v = g.constant("value", {1, 1, 1, dim}, value, true);
  Tensor loc = g.constant("locations", {1, queries, 1, 1, points, 2}, locations);
  Tensor w = g.constant("weights", {1, queries, 1, 1, points}, weights);
  Tensor out = ms_deform_attn_core(v, to_shapes(levels), loc, w, {DeformValueGrad::Deterministic});
  g.backward_from(out, g.constant("seed", out.shape(), seed));
  std::vector<float> got = g.read(g.grad(v));
  // The output is linear in value: central differences with a unit step are exact up to rounding.
  auto objective = [&](const Values& x) {
    Values o = ref::ms_deform_attn(x, levels, to_double(locations), to_double(weights), s);
    double sum = 0;
    for (size_t i = 0; i < o.size(); ++i) sum += o[i] * double(seed[i]);
    return sum;
  };
  for (size_t d = 0; d < size_t(dim); ++d) {
    Values plus = to_double(value), minus = plus;
    plus[d] += 1.0;
    minus[d] -= 1.0;
    double want = (objective(plus) - objective(minus)) / 2.0;
    EXPECT_NEAR(got[d], want, 1e-4 * (1.0 + std::abs(want))) << "column " << d;
  }
}

TEST(DeformableAttention, ModuleInitializationIsDeformableDetrs) {
  Graph g(device(), Graph::Mode::Eager);
  MSDeformAttnConfig config{16, 2, 8, 3, DeformValueGrad::Auto};
  MSDeformAttn attn(g, "encoder.self_attn", config);
  std::vector<float> bias = g.read(g.find("encoder.self_attn.sampling_offsets.bias"));
  ASSERT_EQ(bias.size(), size_t(8 * 2 * 3 * 2));
  // Head m looks along 45 m degrees; the larger of |x|, |y| is scaled to 1, then to p + 1 for point p.
  const double dir[8][2] = {{1, 0}, {1, 1}, {0, 1}, {-1, 1}, {-1, 0}, {-1, -1}, {0, -1}, {1, -1}};
  for (size_t m = 0; m < 8; ++m)
    for (size_t l = 0; l < 2; ++l)
      for (size_t p = 0; p < 3; ++p)
        for (size_t c = 0; c < 2; ++c)
          EXPECT_NEAR(bias[((m * 2 + l) * 3 + p) * 2 + c], dir[m][c] * double(p + 1), 1e-6) << m << " " << p;
  for (const char* zero : {"sampling_offsets.weight", "attention_weights.weight", "attention_weights.bias",
                           "value_proj.bias", "output_proj.bias"})
    for (float x : g.read(g.find(std::string("encoder.self_attn.") + zero))) ASSERT_EQ(x, 0.0f) << zero;
  double bound = std::sqrt(6.0 / 32.0);
  for (const char* proj : {"value_proj.weight", "output_proj.weight"}) {
    std::vector<float> w = g.read(g.find(std::string("encoder.self_attn.") + proj));
    ASSERT_EQ(w.size(), 256u);
    double max_abs = 0;
    for (float x : w) max_abs = std::max(max_abs, double(std::abs(x)));
    EXPECT_LE(max_abs, bound) << proj;
    EXPECT_GT(max_abs, 0.8 * bound) << proj;  // uniform over the xavier range, not a narrower one
  }
}

TEST(DeformableAttention, ArgumentErrorsNameTheTensor) {
  Graph g(device(), Graph::Mode::Eager);
  std::vector<SpatialShape> levels = {{2, 3}, {1, 2}};
  auto t = [&](const std::string& name, const Shape& shape) {
    return g.constant(name, shape, std::vector<float>(size_t(numel(shape)), 0.5f));
  };
  Tensor value = t("value", {1, 8, 2, 4}), loc = t("loc", {1, 3, 2, 2, 1, 2}), w = t("w", {1, 3, 2, 2, 1});
  expect_error([&] { ms_deform_attn_core(t("flat", {1, 8, 8}), levels, loc, w); }, {"ms_deform_attn", "flat"});
  expect_error([&] { ms_deform_attn_core(t("short", {1, 7, 2, 4}), levels, loc, w); }, {"short", "sum to 8"});
  expect_error([&] { ms_deform_attn_core(value, levels, t("loc3", {1, 3, 2, 3, 1, 2}), w); }, {"loc3", "L = 2"});
  expect_error([&] { ms_deform_attn_core(value, levels, loc, t("w2", {1, 3, 2, 2, 2})); }, {"w2", "[N, Q, M, L, P]"});
  expect_error([&] { ms_deform_attn_core(value, {}, loc, w); }, {"0 spatial shapes"});
  std::vector<SpatialShape> nine(9, SpatialShape{1, 1});
  expect_error([&] { ms_deform_attn_core(t("v9", {1, 9, 2, 4}), nine, loc, w); }, {"9 spatial shapes"});
  MSDeformAttn attn(MSDeformAttnConfig{8, 2, 2, 1, DeformValueGrad::Auto},
                    {t("so.w", {8, 8}), t("so.b", {8}), t("aw.w", {4, 8}), t("aw.b", {4}), t("vp.w", {8, 8}),
                     t("vp.b", {8}), t("op.w", {8, 8}), t("op.b", {8})});
  Tensor query = t("query", {1, 3, 8}), flat = t("input_flatten", {1, 8, 8});
  expect_error([&] { attn(query, t("ref3", {1, 3, 2, 3}), flat, levels); }, {"MSDeformAttn", "ref3", "2 or 4"});
  expect_error([&] { attn(query, t("ref", {1, 3, 2, 2}), flat, levels, t("mask", {1, 7})); }, {"mask", "[N, S]"});
  expect_error(
      [&] {
        MSDeformAttn(MSDeformAttnConfig{8, 2, 2, 1, DeformValueGrad::Auto},
                     {t("so.w2", {8, 7}), {}, t("aw.w", {4, 8}), {}, t("vp.w", {8, 8}), {}, t("op.w", {8, 8}), {}});
      },
      {"sampling_offsets", "so.w2"});
}

}  // namespace
}  // namespace vkp::test
