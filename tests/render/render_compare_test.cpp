// The depth term of render-and-compare alignment (render/render_compare.h): which pixels it counts and what it
// sums there, against the formula evaluated on the host from the rendering it was given.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "render/render_compare.h"
#include "render/renderer.h"
#include "render_test_support.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// A box 400 mm away; the observed depth is the rendering's plus 10 mm in the left third of the image, missing in
// the middle third and plus 40 mm in the right third (where no triangle covers a pixel the rendering has no
// depth, so those pixels never count).
TEST(RenderDepthLoss, CountsThePixelsWithBothDepthsAndSaturates) {
  constexpr int W = 30, H = 21;
  constexpr double kScale = 20.0;
  MeshLibrary library;
  library.add(make_box(60, 40, 30));
  std::array<double, 9> r = rotation({0.4, 0.5, 0.2});
  std::vector<float> pose;
  for (int row = 0; row < 3; ++row) {
    for (int c = 0; c < 3; ++c) pose.push_back(float(r[size_t(3 * row + c)]));
    pose.push_back(row == 2 ? 400.0f : 0.0f);
  }
  auto observed_from = [&](const std::vector<float>& depth) {
    std::vector<float> o(2 * W * H, 0.0f);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = size_t(y * W + x);
        const int third = 3 * x / W;
        if (third == 1) continue;
        o[i] = depth[i] + (third == 0 ? 10.0f : 40.0f);
        o[W * H + i] = 1.0f;
      }
    return o;
  };
  // First the rendering alone, for its depth and coverage.
  std::vector<float> depth, coverage;
  {
    Graph g(device(), Graph::Mode::Capture);
    RenderTensors rt = render(library.to_graph(g), g.constant_int("ids", {1}, {0}), g.constant("pose", {1, 3, 4}, pose),
                              g.constant("k", {1, 4}, {300, 300, 14.5, 10}), Tensor(), W, H);
    g.retain(rt.depth);
    g.retain(rt.coverage);
    test::expect_error([&] { render_depth_loss(rt, g.input("wrong", {1, 1, H, W}), kScale); }, {"wrong", "[B, 2, H, W]"});
    CompiledStep step = g.compile();
    step.run();
    depth = step.read(rt.depth);
    coverage = step.read(rt.coverage);
  }
  Graph g(device(), Graph::Mode::Capture);
  RenderTensors rt = render(library.to_graph(g), g.constant_int("ids", {1}, {0}), g.constant("pose", {1, 3, 4}, pose),
                            g.constant("k", {1, 4}, {300, 300, 14.5, 10}), Tensor(), W, H);
  Tensor observed = g.input("observed", {1, 2, H, W});
  Tensor loss = render_depth_loss(rt, observed, kScale);
  g.retain(loss);
  CompiledStep step = g.compile();
  step.upload(observed, observed_from(depth));
  step.run();
  auto rho = [](double x) { return x * x / (x * x + 1); };
  double sum = 0, count = 0;
  size_t per_third[3] = {0, 0, 0};
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const int third = 3 * x / W;
      if (coverage[size_t(y * W + x)] == 0 || third == 1) continue;
      sum += rho((third == 0 ? 10.0 : 40.0) / kScale);
      count += 1;
      ++per_third[third];
    }
  ASSERT_GT(per_third[0], 20u);
  ASSERT_GT(per_third[2], 20u);
  EXPECT_NEAR(step.read(loss)[0], sum / count, 1e-5);

  // Nothing observed: no pixel counts, and the term is 0 (not 0 / 0).
  step.upload(observed, std::vector<float>(2 * W * H, 0.0f));
  step.run();
  EXPECT_EQ(step.read(loss)[0], 0.0f);
}

}  // namespace
}  // namespace vkp::test
