// crop_resize through the op harness (forward vs float64, image gradient vs central differences, odd sizes and
// windows inside, across and beyond the image), plus hand-computed values and argument errors.
#include "layers/ops/crop_resize.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "op_harness.h"
#include "reference/crop_resize_ref.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// windows: x0, y0, width, height per item.
OpCase crop_case(const std::string& label, Shape s, std::vector<float> windows, int64_t out_h, int64_t out_w) {
  OpCase c;
  c.name = "crop_resize/" + shape_str(s) + "_to_" + std::to_string(out_h) + "x" + std::to_string(out_w) + "_" + label;
  c.input_shapes = {s, {s[0], 4}};
  c.no_grad = {1};
  c.adjust_input = [windows](int input, std::vector<float>& v) {
    if (input == 1) v = windows;
  };
  c.build = [out_h, out_w](Graph&, const std::vector<Tensor>& x) { return crop_resize(x[0], x[1], out_h, out_w); };
  c.reference = [s, out_h, out_w](const std::vector<Values>& x) {
    return ref::crop_resize(x[0], s, x[1], out_h, out_w);
  };
  return c;
}

VKPOSE_OP_CASES(crop_resize) {
  return {
      // Zoom in (window smaller than the output), zoom out, and one window partly outside the image.
      crop_case("inside_zoom", {2, 3, 7, 9}, {1.3f, 0.7f, 4.6f, 3.9f, 2.2f, 1.1f, 6.1f, 5.3f}, 5, 6),
      crop_case("across_border", {2, 2, 9, 11}, {-2.4f, -1.7f, 6.3f, 5.1f, 7.2f, 5.6f, 6.9f, 6.3f}, 7, 5),
      crop_case("batch1_shrink", {1, 1, 13, 11}, {0.4f, 0.9f, 10.1f, 12.3f}, 4, 3),
      crop_case("beyond_image", {1, 2, 5, 6}, {-3.3f, -2.1f, 12.7f, 9.4f}, 6, 7),
  };
}

TEST(CropResize, HandComputedValues) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor image = g.input("image", {4, 1, 2, 2});
  Tensor crops = g.input("crops", {4, 4});
  g.write(image, {1, 2, 3, 4, 1, 2, 3, 4, 1, 2, 3, 4, 1, 2, 3, 4});
  // Item 0: the whole 2x2 image at 2x2 samples each pixel centre. Item 1: one sample at the image centre (0.5,
  // 0.5), the mean. Item 2: the window of pixel (1, 0) alone. Item 3: a 2x2 window starting one pixel up-left of
  // the image, one sample at (-0.5, -0.5): a quarter of pixel (0, 0), the rest zero padding.
  g.write(crops, {0, 0, 2, 2, 0, 0, 2, 2, 1, 0, 1, 1, -1, -1, 2, 2});
  Tensor all = crop_resize(image, crops, 2, 2);
  std::vector<float> y = g.read(all);
  EXPECT_FLOAT_EQ(y[0], 1);
  EXPECT_FLOAT_EQ(y[1], 2);
  EXPECT_FLOAT_EQ(y[2], 3);
  EXPECT_FLOAT_EQ(y[3], 4);
  Tensor one = crop_resize(image, crops, 1, 1);
  std::vector<float> z = g.read(one);
  EXPECT_FLOAT_EQ(z[1], 2.5f);
  EXPECT_FLOAT_EQ(z[2], 2.0f);
  EXPECT_FLOAT_EQ(z[3], 0.25f);
}

// The window convention is render()'s: cropping a full-frame rendering gives the rendering of the window itself
// (up to resampling), centroids within a tenth of a crop pixel; half a frame pixel off would be 0.6 of one.
TEST(CropResize, AgreesWithTheRenderersCropWindows) {
  MeshLibrary lib;
  lib.add(make_box(60, 40, 30));
  Graph g(device());
  MeshTensors meshes = lib.to_graph(g);
  Tensor ids = g.input("ids", {1}, DType::I32), poses = g.input("poses", {1, 3, 4}), k = g.input("k", {1, 4}),
         crops = g.input("crops", {1, 4});
  Tensor full = render(meshes, ids, poses, k, Tensor(), 160, 120).mask;
  Tensor cropped = crop_resize(full, crops, 48, 48);
  Tensor direct = render(meshes, ids, poses, k, crops, 48, 48).mask;
  g.retain(cropped);
  g.retain(direct);
  CompiledStep step = g.compile();
  step.upload_int(ids, {0});
  const double c = std::cos(0.4), s = std::sin(0.4);
  step.upload(poses, std::vector<float>{float(c), float(-s), 0, 30, float(s), float(c), 0, -20, 0, 0, 1, 500});
  step.upload(k, std::vector<float>{300, 300, 80, 60});
  step.upload(crops, std::vector<float>{76.6f, 28.3f, 41.3f, 38.2f});
  step.run();
  std::vector<float> a = step.read(cropped), b = step.read(direct);
  auto centroid = [](const std::vector<float>& m) {
    double sx = 0, sy = 0, sum = 0;
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 48; ++x)
        sx += x * m[size_t(48 * y + x)], sy += y * m[size_t(48 * y + x)], sum += m[size_t(48 * y + x)];
    return std::array<double, 3>{sx / sum, sy / sum, sum};
  };
  auto ca = centroid(a), cb = centroid(b);
  ASSERT_GT(cb[2], 200.0);  // the box covers a good part of the window
  EXPECT_NEAR(ca[0], cb[0], 0.1);
  EXPECT_NEAR(ca[1], cb[1], 0.1);
  EXPECT_NEAR(ca[2], cb[2], 0.03 * cb[2]);
}

TEST(CropResize, ErrorsNameTheOpAndTheTensors) {
  Graph g(device(), Graph::Mode::Eager);
  Tensor image = g.input("frames", {2, 3, 8, 8});
  expect_error([&] { crop_resize(image, g.input("windows", {3, 4}), 4, 4); }, {"crop_resize", "windows", "[2, 4]"});
  expect_error([&] { crop_resize(g.input("flat", {2, 64}), g.input("w2", {2, 4}), 4, 4); }, {"crop_resize", "flat"});
  expect_error([&] { crop_resize(image, g.input("w3", {2, 4}), 0, 4); }, {"crop_resize", "output size"});
}

}  // namespace
}  // namespace vkp::test
