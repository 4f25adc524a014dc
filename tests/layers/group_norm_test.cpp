// GroupNorm against a float64 reference through the op harness: odd shapes, with and without the affine.
#include <gtest/gtest.h>

#include <cmath>

#include "layers/group_norm.h"
#include "op_harness.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// x [N, C, spatial...] row-major; gamma, beta [C] or null.
Values group_norm_ref(const Values& x, const Shape& s, int64_t groups, const Values* gamma, const Values* beta) {
  const int64_t n = s[0], c = s[1], spatial = int64_t(x.size()) / (n * c), per = c / groups * spatial;
  Values y(x.size());
  for (int64_t b = 0; b < n; ++b)
    for (int64_t g = 0; g < groups; ++g) {
      const size_t base = size_t((b * groups + g) * per);
      double mean = 0, var = 0;
      for (int64_t i = 0; i < per; ++i) mean += x[base + size_t(i)];
      mean /= double(per);
      for (int64_t i = 0; i < per; ++i) var += (x[base + size_t(i)] - mean) * (x[base + size_t(i)] - mean);
      var /= double(per);
      for (int64_t i = 0; i < per; ++i) {
        const size_t channel = size_t(g * (c / groups) + i / spatial);
        double v = (x[base + size_t(i)] - mean) / std::sqrt(var + 1e-5);
        if (gamma) v *= (*gamma)[channel];
        if (beta) v += (*beta)[channel];
        y[base + size_t(i)] = v;
      }
    }
  return y;
}

OpCase group_norm_case(Shape s, int64_t groups, bool affine) {
  OpCase k;
  k.name = "group_norm/" + shape_str(s) + "_g" + std::to_string(groups) + (affine ? "_affine" : "");
  k.input_shapes = {s};
  if (affine) k.input_shapes.push_back({s[1]}), k.input_shapes.push_back({s[1]});
  k.build = [groups, affine](Graph&, const std::vector<Tensor>& in) {
    return group_norm(in[0], groups, affine ? in[1] : Tensor(), affine ? in[2] : Tensor());
  };
  k.reference = [s, groups, affine](const std::vector<Values>& in) {
    return group_norm_ref(in[0], s, groups, affine ? &in[1] : nullptr, affine ? &in[2] : nullptr);
  };
  return k;
}

VKPOSE_OP_CASES(group_norm) {
  return {group_norm_case({2, 6, 5, 3}, 3, true), group_norm_case({3, 5, 7}, 5, false),
          group_norm_case({1, 4, 3, 5}, 1, true)};
}

TEST(GroupNorm, ModuleDeclaresAffineAndRejectsBadGroups) {
  Graph g(device(), Graph::Mode::Eager);
  GroupNorm norm(g, "gn", 2, 6);
  EXPECT_EQ(norm.weight.shape(), (Shape{6}));
  EXPECT_EQ(g.read(norm.weight)[5], 1.0f);
  Tensor x = g.constant("x", {1, 6, 2, 2}, random_floats(24, 3));
  EXPECT_EQ(norm(x).shape(), x.shape());
  expect_error([&] { GroupNorm(g, "bad", 4, 6); }, {"GroupNorm", "bad", "6 channels", "4 groups"});
  expect_error([&] { group_norm(x, 4, {}, {}); }, {"group_norm", "4 groups"});
}

}  // namespace
}  // namespace vkp::test
