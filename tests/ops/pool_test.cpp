// Pooling and resizing (max, avg, adaptive avg, global avg, bilinear) through the op harness, plus PyTorch's
// documented values, tie-breaking, and argument errors.
#include "layers/ops/pool.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <string>

#include "op_harness.h"
#include "reference/pool_ref.h"
#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

std::string window_label(const ref::PoolWindow& w) {
  std::string s = "k" + std::to_string(w.kernel_h) + "x" + std::to_string(w.kernel_w) + "_s" +
                  std::to_string(w.stride_h) + "x" + std::to_string(w.stride_w);
  if (w.pad_h || w.pad_w) s += "_p" + std::to_string(w.pad_h) + "x" + std::to_string(w.pad_w);
  if (w.dilation_h > 1 || w.dilation_w > 1)
    s += "_d" + std::to_string(w.dilation_h) + "x" + std::to_string(w.dilation_w);
  if (w.ceil_mode) s += "_ceil";
  return s;
}

// Distinct values 2/n apart (the ranks of the random draw): no two elements of a window tie, so the argmax
// is unique and stays put under finite-difference steps.
void spread_without_ties(int, std::vector<float>& v) {
  std::vector<size_t> order(v.size());
  std::iota(order.begin(), order.end(), size_t(0));
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  for (size_t rank = 0; rank < order.size(); ++rank)
    v[order[rank]] = float(-1.0 + 2.0 * double(rank) / double(order.size()));
}

OpCase max_pool_case(Shape s, ref::PoolWindow w) {
  OpCase c;
  c.name = "max_pool2d/" + shape_str(s) + "_" + window_label(w);
  c.input_shapes = {s};
  c.build = [w](Graph&, const std::vector<Tensor>& x) {
    return max_pool2d(x[0], {w.kernel_h, w.kernel_w}, {w.stride_h, w.stride_w}, {w.pad_h, w.pad_w},
                      {w.dilation_h, w.dilation_w}, w.ceil_mode);
  };
  c.reference = [s, w](const std::vector<Values>& x) { return ref::max_pool2d(x[0], s, w); };
  c.adjust_input = spread_without_ties;
  return c;
}

OpCase avg_pool_case(Shape s, ref::PoolWindow w, bool count_include_pad) {
  OpCase c;
  c.name = "avg_pool2d/" + shape_str(s) + "_" + window_label(w) + (count_include_pad ? "" : "_exclude_pad");
  c.input_shapes = {s};
  c.build = [w, count_include_pad](Graph&, const std::vector<Tensor>& x) {
    return avg_pool2d(x[0], {w.kernel_h, w.kernel_w}, {w.stride_h, w.stride_w}, {w.pad_h, w.pad_w}, count_include_pad,
                      w.ceil_mode);
  };
  c.reference = [s, w, count_include_pad](const std::vector<Values>& x) {
    return ref::avg_pool2d(x[0], s, w, count_include_pad);
  };
  return c;
}

OpCase adaptive_case(Shape s, int64_t out_h, int64_t out_w) {
  OpCase c;
  c.name = "adaptive_avg_pool2d/" + shape_str(s) + "_to_" + std::to_string(out_h) + "x" + std::to_string(out_w);
  c.input_shapes = {s};
  c.build = [out_h, out_w](Graph&, const std::vector<Tensor>& x) { return adaptive_avg_pool2d(x[0], out_h, out_w); };
  c.reference = [s, out_h, out_w](const std::vector<Values>& x) {
    return ref::adaptive_avg_pool2d(x[0], s, out_h, out_w);
  };
  return c;
}

OpCase global_avg_case(Shape s, bool keepdim) {
  OpCase c;
  c.name = "global_avg_pool/" + shape_str(s) + (keepdim ? "_keepdim" : "");
  c.input_shapes = {s};
  c.build = [keepdim](Graph&, const std::vector<Tensor>& x) { return global_avg_pool(x[0], keepdim); };
  c.reference = [s](const std::vector<Values>& x) { return ref::adaptive_avg_pool2d(x[0], s, 1, 1); };
  return c;
}

OpCase resize_case(Shape s, int64_t out_h, int64_t out_w, bool align_corners) {
  OpCase c;
  c.name = "resize_bilinear/" + shape_str(s) + "_to_" + std::to_string(out_h) + "x" + std::to_string(out_w) +
           (align_corners ? "_align_corners" : "");
  c.input_shapes = {s};
  c.build = [out_h, out_w, align_corners](Graph&, const std::vector<Tensor>& x) {
    return resize_bilinear(x[0], out_h, out_w, align_corners);
  };
  c.reference = [s, out_h, out_w, align_corners](const std::vector<Values>& x) {
    return ref::resize_bilinear(x[0], s, out_h, out_w, align_corners);
  };
  return c;
}

VKPOSE_OP_CASES(pool) {
  std::vector<OpCase> cases;
  cases.push_back(max_pool_case({2, 3, 8, 8}, {2, 2, 2, 2}));
  cases.push_back(max_pool_case({1, 2, 11, 13}, {3, 3, 2, 2, 1, 1}));  // the ResNet stem's pool
  cases.push_back(max_pool_case({1, 2, 8, 8}, {3, 3, 2, 2, 0, 0, 1, 1, true}));
  cases.push_back(max_pool_case({1, 2, 11, 13}, {2, 2, 2, 2, 0, 0, 1, 1, true}));
  cases.push_back(max_pool_case({1, 1, 9, 10}, {3, 3, 1, 1, 1, 1, 2, 2}));
  cases.push_back(max_pool_case({2, 1, 7, 9}, {2, 3, 1, 2, 1, 0}));
  for (bool include : {true, false}) {
    cases.push_back(avg_pool_case({1, 2, 11, 13}, {3, 3, 2, 2, 1, 1}, include));
    cases.push_back(avg_pool_case({1, 1, 8, 8}, {3, 3, 2, 2, 1, 1, 1, 1, true}, include));  // window past the pad
  }
  cases.push_back(avg_pool_case({2, 3, 8, 8}, {2, 2, 2, 2}, true));
  cases.push_back(avg_pool_case({1, 2, 7, 9}, {2, 3, 1, 2, 1, 1, 1, 1, true}, false));
  cases.push_back(adaptive_case({1, 2, 11, 13}, 3, 4));
  cases.push_back(adaptive_case({2, 1, 7, 7}, 7, 7));
  cases.push_back(adaptive_case({2, 3, 7, 7}, 1, 1));
  cases.push_back(adaptive_case({1, 2, 5, 7}, 3, 2));  // overlapping windows
  cases.push_back(adaptive_case({1, 1, 3, 4}, 5, 7));  // more outputs than inputs
  cases.push_back(global_avg_case({2, 3, 5, 7}, false));
  cases.push_back(global_avg_case({2, 3, 5, 7}, true));
  for (bool align : {false, true}) {
    cases.push_back(resize_case({1, 2, 5, 7}, 11, 13, align));
    cases.push_back(resize_case({2, 1, 11, 13}, 4, 5, align));
    cases.push_back(resize_case({1, 1, 13, 12}, 3, 4, align));  // below half size: some inputs unread
    cases.push_back(resize_case({1, 2, 5, 7}, 5, 7, align));
    cases.push_back(resize_case({1, 1, 4, 5}, 1, 1, align));
  }
  return cases;
}

// interpolate([[1, 2], [3, 4]], size=4, mode='bilinear') as PyTorch prints it.
TEST(pool, ResizeBilinearMatchesPyTorchValues) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {1, 1, 2, 2}, {1, 2, 3, 4});
  std::vector<float> half_pixel = {1.0f, 1.25f, 1.75f, 2.0f, 1.5f, 1.75f, 2.25f, 2.5f,
                                   2.5f, 2.75f, 3.25f, 3.5f, 3.0f, 3.25f, 3.75f, 4.0f};
  std::vector<float> corners = {1.0f,     4.0f / 3, 5.0f / 3, 2.0f,      5.0f / 3, 2.0f,      7.0f / 3,  8.0f / 3,
                                7.0f / 3, 8.0f / 3, 3.0f,     10.0f / 3, 3.0f,     10.0f / 3, 11.0f / 3, 4.0f};
  std::vector<float> got = g.read(resize_bilinear(x, 4, 4, false));
  for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], half_pixel[i], 1e-6) << i;
  got = g.read(resize_bilinear(x, 4, 4, true));
  for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], corners[i], 1e-6) << i;
}

// A tie within a window sends the gradient to the first maximum in row-major order, as PyTorch.
TEST(pool, MaxPoolTiesGoToTheFirstMaximum) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {1, 1, 2, 4}, {0, 5, 5, 5, 5, 5, 1, 2}, true);
  Tensor y = max_pool2d(x, 2, 2);
  EXPECT_EQ(g.read(y), (std::vector<float>{5, 5}));
  g.backward_from(y, g.constant("dy", {1, 1, 1, 2}, {1, 10}));
  EXPECT_EQ(g.read(g.grad(x)), (std::vector<float>{0, 1, 10, 0, 0, 0, 0, 0}));
}

// Overlapping windows (stride < kernel) that share a maximum each send it their gradient.
TEST(pool, MaxPoolSharedMaximumGathersEveryWindow) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {1, 1, 1, 5}, {0, 1, 9, 1, 0}, true);
  Tensor y = max_pool2d(x, {1, 3}, {1, 1});
  g.backward_from(y, g.constant("dy", y.shape(), {1, 2, 4}));
  EXPECT_EQ(g.read(g.grad(x)), (std::vector<float>{0, 0, 7, 0, 0}));
}

TEST(pool, ErrorsNameTheOpTheInputAndTheShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("feature", {1, 2, 4, 4}, std::vector<float>(32, 0.0f));
  Tensor flat = g.constant("flat", {2, 16}, std::vector<float>(32, 0.0f));
  expect_error([&] { max_pool2d(flat, 2, 2); }, {"max_pool2d", "'flat'", "[N, C, H, W]", "[2, 16]"});
  expect_error([&] { max_pool2d(x, 3, 1, 2); }, {"max_pool2d", "half the kernel", "'feature'", "[1, 2, 4, 4]", "3x3"});
  expect_error([&] { avg_pool2d(x, 5, 1); }, {"avg_pool2d", "output would be 0x0", "'feature'"});
  expect_error([&] { max_pool2d(x, 2, 0); }, {"max_pool2d", "positive", "stride 0x0"});
  expect_error([&] { adaptive_avg_pool2d(x, 0, 3); }, {"adaptive_avg_pool2d", "0x3", "'feature'"});
  expect_error([&] { resize_bilinear(flat, 4, 4, false); }, {"resize_bilinear", "'flat'", "[2, 16]"});
  expect_error([&] { global_avg_pool(flat); }, {"global_avg_pool", "'flat'"});
}

}  // namespace
}  // namespace vkp::test
