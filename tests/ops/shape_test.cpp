// Shape ops (flatten, permute/transpose, concat, slice, index_select, unbind) through the op harness, plus their errors
// and their behaviour inside a compiled step.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <numeric>

#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "op_harness.h"
#include "reference/tensor_ref.h"
#include "runtime/error.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

std::string ints_str(const std::vector<int>& v) {
  std::string s;
  for (int a : v) s += std::to_string(a);
  return s;
}

Values permute_ref(const Values& x, const Shape& s, const std::vector<int>& order) {
  Shape out;
  for (int a : order) out.push_back(s[size_t(a)]);
  auto st = ref::strides_of(s);
  Values y(x.size());
  for (int64_t i = 0; i < numel(out); ++i) {
    auto c = ref::coord_of(i, out);
    int64_t src = 0;
    for (size_t d = 0; d < c.size(); ++d) src += c[d] * st[size_t(order[d])];
    y[size_t(i)] = x[size_t(src)];
  }
  return y;
}

Values concat_ref(const std::vector<Values>& xs, const std::vector<Shape>& shapes, int axis) {
  Shape out = shapes[0];
  out[size_t(axis)] = 0;
  for (const Shape& s : shapes) out[size_t(axis)] += s[size_t(axis)];
  Values y(size_t(numel(out)));
  for (int64_t i = 0; i < numel(out); ++i) {
    auto c = ref::coord_of(i, out);
    size_t k = 0;
    while (c[size_t(axis)] >= shapes[k][size_t(axis)]) c[size_t(axis)] -= shapes[k++][size_t(axis)];
    auto st = ref::strides_of(shapes[k]);
    int64_t src = 0;
    for (size_t d = 0; d < c.size(); ++d) src += c[d] * st[d];
    y[size_t(i)] = xs[k][size_t(src)];
  }
  return y;
}

Values slice_ref(const Values& x, const Shape& s, int axis, int64_t start, int64_t end, int64_t step) {
  Shape out = s;
  out[size_t(axis)] = (end - start + step - 1) / step;
  auto st = ref::strides_of(s);
  Values y(size_t(numel(out)));
  for (int64_t i = 0; i < numel(out); ++i) {
    auto c = ref::coord_of(i, out);
    c[size_t(axis)] = start + c[size_t(axis)] * step;
    int64_t src = 0;
    for (size_t d = 0; d < c.size(); ++d) src += c[d] * st[d];
    y[size_t(i)] = x[size_t(src)];
  }
  return y;
}

Values index_select_ref(const Values& x, const Shape& s, int axis, const std::vector<int32_t>& index) {
  Shape out = s;
  out[size_t(axis)] = int64_t(index.size());
  auto st = ref::strides_of(s);
  Values y(size_t(numel(out)));
  for (int64_t i = 0; i < numel(out); ++i) {
    auto c = ref::coord_of(i, out);
    c[size_t(axis)] = index[size_t(c[size_t(axis)])];
    int64_t src = 0;
    for (size_t d = 0; d < c.size(); ++d) src += c[d] * st[d];
    y[size_t(i)] = x[size_t(src)];
  }
  return y;
}

OpCase permute_case(Shape s, std::vector<int> order) {
  OpCase c;
  c.name = "permute/" + shape_str(s) + "_" + ints_str(order);
  c.input_shapes = {s};
  c.build = [order](Graph&, const std::vector<Tensor>& x) { return permute(x[0], order); };
  c.reference = [s, order](const std::vector<Values>& x) { return permute_ref(x[0], s, order); };
  return c;
}

OpCase transpose_case(Shape s, int a, int b) {
  OpCase c;
  c.name = "transpose/" + shape_str(s) + "_" + std::to_string(a) + std::to_string(b);
  c.input_shapes = {s};
  c.build = [a, b](Graph&, const std::vector<Tensor>& x) { return transpose(x[0], a, b); };
  std::vector<int> order(s.size());
  std::iota(order.begin(), order.end(), 0);
  std::swap(order[size_t(a < 0 ? a + int(s.size()) : a)], order[size_t(b < 0 ? b + int(s.size()) : b)]);
  c.reference = [s, order](const std::vector<Values>& x) { return permute_ref(x[0], s, order); };
  return c;
}

OpCase concat_case(std::vector<Shape> shapes, int axis) {
  OpCase c;
  c.name = "concat/axis" + std::to_string(axis);
  for (const Shape& s : shapes) c.name += "_" + shape_str(s);
  c.input_shapes = shapes;
  c.build = [axis](Graph&, const std::vector<Tensor>& x) { return concat(x, axis); };
  int ax = axis < 0 ? axis + int(shapes[0].size()) : axis;
  c.reference = [shapes, ax](const std::vector<Values>& x) { return concat_ref(x, shapes, ax); };
  return c;
}

OpCase slice_case(Shape s, int axis, int64_t start, int64_t end, int64_t step) {
  OpCase c;
  c.name = "slice/" + shape_str(s) + "_axis" + std::to_string(axis) + "_" + std::to_string(start) + "to" +
           std::to_string(end) + "by" + std::to_string(step);
  c.input_shapes = {s};
  c.build = [=](Graph&, const std::vector<Tensor>& x) { return slice(x[0], axis, start, end, step); };
  c.reference = [=](const std::vector<Values>& x) { return slice_ref(x[0], s, axis, start, end, step); };
  return c;
}

OpCase index_select_case(Shape s, int axis, std::vector<int32_t> index) {
  OpCase c;
  c.name = "index_select/" + shape_str(s) + "_axis" + std::to_string(axis) + "_m" + std::to_string(index.size());
  c.input_shapes = {s};
  c.build = [axis, index](Graph& g, const std::vector<Tensor>& x) {
    return index_select(x[0], axis, g.constant_int("index", {int64_t(index.size())}, index));
  };
  c.reference = [s, axis, index](const std::vector<Values>& x) { return index_select_ref(x[0], s, axis, index); };
  return c;
}

OpCase flatten_case(Shape s, int start_axis) {
  OpCase c;
  c.name = "flatten/" + shape_str(s) + "_from" + std::to_string(start_axis);
  c.input_shapes = {s};
  c.build = [start_axis](Graph&, const std::vector<Tensor>& x) { return flatten(x[0], start_axis); };
  c.reference = [](const std::vector<Values>& x) { return x[0]; };
  return c;
}

// unbind, with the slabs listed in `use` flattened and joined in that order; a slab left out gets no gradient.
OpCase unbind_case(Shape s, int axis, std::vector<int64_t> use) {
  OpCase c;
  c.name = "unbind/" + shape_str(s) + "_axis" + std::to_string(axis) + "_use" + std::to_string(use.size());
  c.input_shapes = {s};
  c.build = [axis, use](Graph&, const std::vector<Tensor>& x) {
    std::vector<Tensor> slabs = unbind(x[0], axis), picked;
    for (int64_t k : use) picked.push_back(reshape(slabs[size_t(k)], {-1}));
    return concat(picked, 0);
  };
  int ax = axis < 0 ? axis + int(s.size()) : axis;
  c.reference = [s, ax, use](const std::vector<Values>& x) {
    Values out;
    for (int64_t k : use) {
      Values slab = slice_ref(x[0], s, ax, k, k + 1, 1);
      out.insert(out.end(), slab.begin(), slab.end());
    }
    return out;
  };
  return c;
}

VKPOSE_OP_CASES(shape) {
  std::vector<OpCase> cases;
  std::vector<int> order = {0, 1, 2};
  do cases.push_back(permute_case({2, 3, 5}, order));
  while (std::next_permutation(order.begin(), order.end()));
  cases.push_back(permute_case({2, 3, 4, 5}, {0, 2, 3, 1}));
  cases.push_back(permute_case({3, 1, 4, 1, 2, 3}, {5, 3, 0, 2, 4, 1}));  // rank 6, unit axes collapse
  cases.push_back(permute_case({1, 7, 1}, {2, 1, 0}));                    // only unit axes move: a view
  cases.push_back(transpose_case({7, 9}, 0, 1));
  cases.push_back(transpose_case({2, 3, 5}, 0, 2));
  cases.push_back(transpose_case({2, 3, 4, 5}, -1, -2));

  cases.push_back(concat_case({{3, 5}, {2, 5}}, 0));
  cases.push_back(concat_case({{3, 5}, {3, 7}}, 1));
  cases.push_back(concat_case({{3, 5}, {1, 5}, {5, 5}}, 0));
  cases.push_back(concat_case({{2, 3, 5}, {2, 1, 5}, {2, 7, 5}}, 1));
  cases.push_back(concat_case({{2, 3, 5}, {2, 3, 3}}, 2));
  cases.push_back(concat_case({{3, 1, 5}, {3, 1, 1}, {3, 1, 3}}, -1));

  // Innermost runs of multiples of 8 words: the CPU profile's block copies (head permutes, q / k / v slabs).
  cases.push_back(permute_case({2, 3, 4, 8}, {0, 2, 1, 3}));
  cases.push_back(permute_case({2, 5, 3, 2, 16}, {2, 0, 3, 1, 4}));
  cases.push_back(unbind_case({3, 2, 16}, 0, {1, 2, 0}));
  cases.push_back(unbind_case({3, 2, 16}, 1, {1}));
  cases.push_back(concat_case({{3, 8}, {2, 8}}, 0));
  cases.push_back(unbind_case({3, 4, 5}, 0, {2, 0, 1}));
  cases.push_back(unbind_case({3, 4, 5}, 1, {3, 1}));
  cases.push_back(unbind_case({2, 3, 4}, -1, {0, 1, 2, 3}));

  cases.push_back(slice_case({7, 5}, 0, 0, 4, 1));
  cases.push_back(slice_case({7, 5}, 0, 3, 7, 1));
  cases.push_back(slice_case({7, 5}, 1, 0, 5, 2));
  cases.push_back(slice_case({3, 9, 4}, 1, 4, 9, 2));
  cases.push_back(slice_case({3, 9, 4}, 1, 3, 8, 1));
  cases.push_back(slice_case({3, 4, 11}, 2, 5, 11, 2));
  cases.push_back(slice_case({3, 4, 11}, 2, 0, 11, 3));

  cases.push_back(index_select_case({5, 3}, 0, {4, 0, 4, 2, 0, 4}));
  cases.push_back(index_select_case({2, 6, 3}, 1, {1, 5, 1, 1, 0}));
  cases.push_back(index_select_case({3, 7}, 1, {6}));
  cases.push_back(index_select_case({2, 3, 4}, 2, {3, 3, 0, 1, 3, 2, 0}));

  cases.push_back(flatten_case({2, 3, 5}, 1));
  cases.push_back(flatten_case({2, 3, 4, 5}, 2));
  cases.push_back(flatten_case({2, 3, 5}, 0));
  return cases;
}

// --- errors name the op, the tensor and the shapes ---

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(concat, ErrorNamesTensorAndShapes) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor a = g.constant("a", {2, 5}, std::vector<float>(10, 0.0f));
  Tensor b = g.constant("b", {3, 4}, std::vector<float>(12, 0.0f));
  EXPECT_EQ(error_of([&] { concat({a, b}, 1); }),
            "concat: 'b' has shape [3, 4], expected [2, *] with matching dims except axis 1");
  Tensor c = g.constant("c", {2, 5, 1}, std::vector<float>(10, 0.0f));
  EXPECT_NE(error_of([&] { concat({a, c}, 0); }).find("'c' has shape [2, 5, 1]"), std::string::npos);
  EXPECT_NE(error_of([&] { concat({a, a}, 2); }).find("concat: axis 2"), std::string::npos);
  EXPECT_EQ(error_of([&] { concat({}, 0); }), "concat: no inputs");
}

TEST(permute, RejectsBadOrdersAndUncollapsibleRanks) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {2, 3, 5}, std::vector<float>(30, 0.0f));
  EXPECT_EQ(error_of([&] { permute(x, {0, 0, 1}); }),
            "permute: order [0, 0, 1] is not a permutation of the 3 axes of 'x' of shape [2, 3, 5]");
  EXPECT_NE(error_of([&] { permute(x, {1, 0}); }).find("permute: order [1, 0]"), std::string::npos);
  EXPECT_NE(error_of([&] { transpose(x, 0, 3); }).find("transpose: axis 3 is out of range for 'x' of shape [2, 3, 5]"),
            std::string::npos);
  // Seven axes that no merge can reduce exceed the kernel's rank 6.
  Tensor big = g.constant("big", Shape(7, 2), std::vector<float>(128, 0.0f));
  EXPECT_NE(error_of([&] { permute(big, {6, 5, 4, 3, 2, 1, 0}); }).find("permute: copying 'big'"), std::string::npos);
  // Seven axes of which two stay adjacent collapse to six and work.
  std::vector<float> v(128);
  std::iota(v.begin(), v.end(), 0.0f);
  Tensor big2 = g.constant("big2", Shape(7, 2), v);
  std::vector<int> order = {5, 6, 4, 3, 2, 1, 0};
  std::vector<float> got = g.read(permute(big2, order));
  Values want = permute_ref(to_double(v), Shape(7, 2), order);
  for (size_t i = 0; i < got.size(); ++i) ASSERT_EQ(double(got[i]), want[i]) << i;
}

TEST(slice, RejectsBadArgumentsAndBoundsLikePython) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {4, 6}, std::vector<float>(24, 0.0f));
  EXPECT_EQ(error_of([&] { slice(x, 1, 0, 6, 0); }), "slice: step 0 for 'x' of shape [4, 6] must be at least 1");
  EXPECT_EQ(error_of([&] { slice(x, 1, 4, 2); }),
            "slice: start 4, end 2, step 1 select no element of axis 1 (size 6) of 'x' of shape [4, 6]");
  EXPECT_NE(error_of([&] { slice(x, -3, 0, 1); }).find("slice: axis -3"), std::string::npos);
  // Negative positions count from the end, ends past the axis clamp, the whole axis is x itself.
  EXPECT_EQ(slice(x, 1, -4, 100, 2).shape(), (Shape{4, 2}));
  EXPECT_EQ(slice(x, 0, 0, 4), x);
}

TEST(flatten, RejectsAxisOutOfRange) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {4, 6}, std::vector<float>(24, 0.0f));
  EXPECT_EQ(error_of([&] { flatten(x, 2); }), "flatten: axis 2 is out of range for 'x' of shape [4, 6]");
  EXPECT_EQ(flatten(x, -1), x);
}

TEST(index_select, ChecksHostKnownIndices) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor x = g.constant("x", {2, 5, 3}, std::vector<float>(30, 0.0f));
  Tensor bad = g.constant_int("idx", {3}, {0, 5, 1});
  EXPECT_EQ(error_of([&] { index_select(x, 1, bad); }),
            "index_select: index 'idx' holds 5 at position 1, outside [0, 5) for axis 1 of 'x' of shape [2, 5, 3]");
  Tensor negative = g.constant_int("neg", {1}, {-1});
  EXPECT_NE(error_of([&] { index_select(x, 0, negative); }).find("holds -1 at position 0"), std::string::npos);
  Tensor as_float = g.constant("fidx", {2}, {0.0f, 1.0f});
  EXPECT_EQ(error_of([&] { index_select(x, 0, as_float); }),
            "index_select: index 'fidx' must be a 1-D i32 tensor, is f32 of shape [2]");
  Tensor two_d = g.constant_int("idx2", {1, 2}, {0, 1});
  EXPECT_NE(error_of([&] { index_select(x, 0, two_d); }).find("is i32 of shape [1, 2]"), std::string::npos);

  // Captured graphs check constant indices too.
  Graph cg(device(), Graph::Mode::Capture);
  Tensor cx = cg.input("x", {4, 2});
  EXPECT_NE(error_of([&] { index_select(cx, 0, cg.constant_int("idx", {2}, {3, 4})); }).find("holds 4 at position 1"),
            std::string::npos);
}

// Indices only the device sees (a captured graph's input) are not checked: the kernel writes 0 for those out of
// range and their gradient rows go nowhere.
TEST(index_select, WritesZeroForOutOfRangeDeviceIndices) {
  Graph g(device(), Graph::Mode::Capture);
  std::vector<float> xv = random_floats(12, 5);
  Tensor x = g.constant("x", {4, 3}, xv, true);
  Tensor idx = g.input("idx", {4}, DType::I32);
  Tensor y = index_select(x, 0, idx);
  std::vector<float> w = random_floats(12, 6);
  g.backward_from(y, g.constant("dy", y.shape(), w));
  Tensor gx = g.grad(x);
  g.retain(gx);
  CompiledStep step = g.compile();
  step.upload_int(idx, {2, -1, 4, 2});
  step.run();
  std::vector<float> got = step.read(y);
  std::vector<float> grad = step.read(gx);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(got[size_t(k)], xv[size_t(6 + k)]);
    EXPECT_EQ(got[size_t(3 + k)], 0.0f);
    EXPECT_EQ(got[size_t(6 + k)], 0.0f);
    EXPECT_EQ(got[size_t(9 + k)], xv[size_t(6 + k)]);
    EXPECT_EQ(grad[size_t(k)], 0.0f);
    EXPECT_EQ(grad[size_t(3 + k)], 0.0f);
    EXPECT_FLOAT_EQ(grad[size_t(6 + k)], w[size_t(k)] + w[size_t(9 + k)]);
    EXPECT_EQ(grad[size_t(9 + k)], 0.0f);
  }
}

// The copies move raw 32-bit words: integers whose bits are float NaNs must come through unchanged.
struct IntTensor {
  Graph g{device(), Graph::Mode::Eager};
  std::vector<int32_t> v;
  Values dv;
  Tensor x;
  IntTensor() {
    for (int32_t i = 0; i < 24; ++i) v.push_back(i % 2 ? 0x7f800001 + i : -7919 * i);
    dv.assign(v.begin(), v.end());
    x = g.constant_int("ints", {2, 3, 4}, v);
  }
  static std::vector<int32_t> ints(const Values& r) { return {r.begin(), r.end()}; }
};

TEST(permute, CopiesIntegerBitsExactly) {
  IntTensor t;
  EXPECT_EQ(t.g.read_int(permute(t.x, {2, 0, 1})), t.ints(permute_ref(t.dv, {2, 3, 4}, {2, 0, 1})));
}

TEST(concat, CopiesIntegerBitsExactly) {
  IntTensor t;
  EXPECT_EQ(t.g.read_int(concat({t.x, t.x}, 1)), t.ints(concat_ref({t.dv, t.dv}, {{2, 3, 4}, {2, 3, 4}}, 1)));
}

TEST(slice, CopiesIntegerBitsExactly) {
  IntTensor t;
  EXPECT_EQ(t.g.read_int(slice(t.x, 2, 1, 4, 2)), t.ints(slice_ref(t.dv, {2, 3, 4}, 2, 1, 4, 2)));
}

TEST(index_select, CopiesIntegerBitsExactly) {
  IntTensor t;
  EXPECT_EQ(t.g.read_int(index_select(t.x, 1, t.g.constant_int("i", {2}, {2, 0}))),
            t.ints(index_select_ref(t.dv, {2, 3, 4}, 1, {2, 0})));
}

// The same ops replayed from one command buffer: several dispatches write one concat output and the slice
// backward writes its zero fill and then the copy, so the recorder's barriers must order them.
TEST(concat, ComposesWithSliceTransposeAndIndexSelectInACompiledStep) {
  Graph g(device(), Graph::Mode::Capture);
  std::vector<float> av = random_floats(15, 11), bv = random_floats(10, 12);
  Tensor a = g.constant("a", {3, 5}, av, true);
  Tensor b = g.input("b", {2, 5});
  Tensor y = concat({transpose(a, 0, 1), transpose(slice(b, 0, 1, 2), 0, 1), transpose(b, 0, 1)}, 1);  // [5, 6]
  Tensor picked = index_select(y, 1, g.constant_int("cols", {4}, {5, 0, 0, 3}));                    // [5, 4]
  Tensor loss = sum(flatten(picked, 0));
  g.backward(loss);
  Tensor ga = g.grad(a);
  g.retain(picked);
  g.retain(ga);
  CompiledStep step = g.compile();
  for (int run = 0; run < 2; ++run) {
    std::vector<float> bvals = random_floats(10, 20 + uint64_t(run));
    step.upload(b, bvals);
    step.run();
    // y[r, c] over c: a[0..3, r], b[1, r], b[0..2, r]
    auto yv = [&](int r, int c) {
      if (c < 3) return av[size_t(c * 5 + r)];
      if (c == 3) return bvals[size_t(5 + r)];
      return bvals[size_t((c - 4) * 5 + r)];
    };
    std::vector<float> got = step.read(picked);
    const int cols[4] = {5, 0, 0, 3};
    for (int r = 0; r < 5; ++r)
      for (int j = 0; j < 4; ++j) EXPECT_EQ(got[size_t(r * 4 + j)], yv(r, cols[j])) << r << "," << j;
    // d loss / d a: a[0, r] is picked twice, a[1..2, r] never.
    std::vector<float> grad = step.read(ga);
    for (int i = 0; i < 15; ++i) EXPECT_EQ(grad[size_t(i)], i < 5 ? 2.0f : 0.0f) << i;
  }
}

}  // namespace
}  // namespace vkp::test
