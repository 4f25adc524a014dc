// The compute renderer against Vulkan's own graphics pipeline on the same device (a second, independent
// rasterizer: lavapipe's fixed-point edge setup and its own clipping).
#include <gtest/gtest.h>

#include "render/graphics_raster.h"
#include "render_test_support.h"
#include "test_support.h"

namespace vkp::test {
namespace {

TEST(RenderVsGraphicsPipeline, SameImagesOnTheSameDevice) {
  Mesh sphere = make_bumpy_sphere(4, 60, 0.15, 4);
  RenderSettings s;
  Renderer r(device(), s);
  r.add_mesh(sphere);
  const int w = 160, h = 120;
  std::vector<RenderItem> items;
  Rng rng(21, "graphics");
  for (int i = 0; i < 3; ++i) {
    RenderItem it;
    it.pose = make_pose(rotation({rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)}),
                        {rng.uniform(-30, 30), rng.uniform(-20, 20), rng.uniform(400, 700)});
    it.intrinsics = {286.2, 286.8, 81.3, 60.5};
    items.push_back(it);
  }
  // One item crosses the near plane: the graphics pipeline clips geometrically, the compute renderer per pixel.
  items[2].pose[11] = 40;
  s.near_mm = 20;
  Renderer near(device(), s);
  near.add_mesh(sphere);
  auto got = r.render({items[0], items[1]}, w, h);
  got.push_back(near.render({items[2]}, w, h)[0]);
  GraphicsRaster gp(device(), sphere, w, h, 3, s);
  gp.draw(items);
  for (int n = 0; n < 3; ++n) {
    RenderedImage want = gp.image(n);
    size_t hw = size_t(w) * size_t(h), mismatch = 0, common = 0, rgb_off = 0, xyz_off = 0;
    double worst_depth = 0;
    for (size_t i = 0; i < hw; ++i) {
      bool a = got[size_t(n)].mask[i] > 0.5f, b = want.mask[i] > 0.5f;
      if (a != b) {
        ++mismatch;
        continue;
      }
      if (!a) continue;
      ++common;
      worst_depth = std::max(worst_depth, double(std::abs(got[size_t(n)].depth[i] - want.depth[i]) / want.depth[i]));
      bool rgb_ok = true, xyz_ok = true;
      for (size_t c = 0; c < 3; ++c) {
        rgb_ok = rgb_ok && std::abs(got[size_t(n)].rgb[c * hw + i] - want.rgb[c * hw + i]) < 0.02f;
        xyz_ok = xyz_ok && std::abs(got[size_t(n)].xyz[c * hw + i] - want.xyz[c * hw + i]) < 0.5f;
      }
      rgb_off += !rgb_ok;
      xyz_off += !xyz_ok;
    }
    SCOPED_TRACE(testing::Message() << "item " << n << ": " << mismatch << " mask mismatches, " << common
                                    << " common, rgb off " << rgb_off << ", xyz off " << xyz_off);
    EXPECT_GT(common, 2000u);
    // Lavapipe snaps vertices to 1/256 pixel; silhouette pixels within that of an edge may differ.
    EXPECT_LT(double(mismatch) / double(hw), 5e-3);
    EXPECT_LT(worst_depth, 2e-3);
    EXPECT_LT(double(rgb_off), 0.01 * double(common));
    EXPECT_LT(double(xyz_off), 0.01 * double(common));
  }
}

}  // namespace
}  // namespace vkp::test
