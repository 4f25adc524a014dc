// The compute renderer against analytic scenes (a plane at known depth, boxes ray-cast exactly, a triangle
// crossing the near plane), against the float64 reference rasterizer, and as a node of a compiled step.
#include "render/renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "layers/ops/eltwise.h"
#include "render/mesh.h"
#include "render_test_support.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

const CameraIntrinsics kLinemod{572.4114, 573.57043, 325.2611, 242.04899};

Mesh quad(const std::array<double, 4>& x, const std::array<double, 4>& y, double z) {
  Mesh m;
  m.name = "quad";
  for (int i = 0; i < 4; ++i)
    m.positions.insert(m.positions.end(), {float(x[size_t(i)]), float(y[size_t(i)]), float(z)});
  m.indices = {0, 1, 2, 0, 2, 3};
  return m;
}

RenderItem item_at(int mesh, std::array<double, 3> axis_angle, std::array<double, 3> t, CameraIntrinsics k = kLinemod) {
  RenderItem it;
  it.mesh = mesh;
  it.pose = make_pose(rotation(axis_angle), t);
  it.intrinsics = k;
  return it;
}

TEST(Render, PlaneAtKnownDepth) {
  const double Z = 500, tx = 12, ty = -7;
  const auto& k = kLinemod;
  // Edges 0.3 px and more away from pixel centres: columns 201..400 and rows 151..300 are inside.
  auto X = [&](double u) { return (u - k.cx) * Z / k.fx - tx; };
  auto Y = [&](double v) { return (v - k.cy) * Z / k.fy - ty; };
  Renderer r(device());
  r.add_mesh(quad({X(200.3), X(400.7), X(400.7), X(200.3)}, {Y(150.2), Y(150.2), Y(300.6), Y(300.6)}, 0));
  auto images = r.render({item_at(0, {0, 0, 0}, {tx, ty, Z})}, 640, 480);
  const RenderedImage& im = images[0];
  const RenderSettings s;
  size_t hw = 640 * 480, wrong_mask = 0;
  double worst_depth = 0, worst_xyz = 0, worst_rgb = 0;
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x) {
      size_t i = size_t(y) * 640 + size_t(x);
      bool inside = x >= 201 && x <= 400 && y >= 151 && y <= 300;
      wrong_mask += (im.mask[i] > 0.5f) != inside;
      if (!inside) {
        EXPECT_EQ(im.depth[i], 0.0f);
        continue;
      }
      worst_depth = std::max(worst_depth, std::abs(im.depth[i] - Z));
      worst_xyz = std::max({worst_xyz, std::abs(im.xyz[i] - X(x)), std::abs(im.xyz[hw + i] - Y(y)),
                            std::abs(double(im.xyz[2 * hw + i]))});
      // Facing the camera: N.L = z / |P|.
      double px = X(x) + tx, py = Y(y) + ty;
      double ndl = Z / std::sqrt(px * px + py * py + Z * Z);
      double want =
          s.default_color[0] * (s.ambient + s.diffuse * ndl) + s.specular * std::pow(2 * ndl * ndl - 1, s.shininess);
      worst_rgb = std::max(worst_rgb, std::abs(im.rgb[i] - want));
    }
  EXPECT_EQ(wrong_mask, 0u);
  EXPECT_LT(worst_depth, 1e-3);
  EXPECT_LT(worst_xyz, 1e-2);
  EXPECT_LT(worst_rgb, 1e-4);
}

// Exact ray casting of a box: the nearest hit t > 0 of the pixel's ray with the slabs, as camera z.
double ray_cast_box(const std::array<double, 12>& pose, const CameraIntrinsics& k, double half, int x, int y) {
  double d[3] = {(x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0};
  // Ray in the model frame: o = -R^T t, dir = R^T d.
  double o[3], dir[3];
  for (int c = 0; c < 3; ++c) {
    o[c] = dir[c] = 0;
    for (int r = 0; r < 3; ++r)
      o[c] -= pose[size_t(4 * r + c)] * pose[size_t(4 * r + 3)], dir[c] += pose[size_t(4 * r + c)] * d[r];
  }
  double t0 = 0, t1 = 1e300;
  for (int a = 0; a < 3; ++a) {
    if (dir[a] == 0) {
      if (std::abs(o[a]) > half) return 0;
      continue;
    }
    double ta = (-half - o[a]) / dir[a], tb = (half - o[a]) / dir[a];
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  return t0 < t1 && t0 > 0 ? t0 : 0;  // t scales d, whose z is 1: t is camera z
}

TEST(Render, BoxesMatchExactRayCasting) {
  // Integer intrinsics put the box's symmetric edges exactly on pixel centres (cx, cy).
  const CameraIntrinsics k{500, 500, 320, 240};
  Renderer r(device());
  r.add_mesh(make_box(100, 100, 100));
  std::vector<RenderItem> items = {
      item_at(0, {0, 0, 0}, {0, -50, 400}, k),          // the top face seen exactly edge-on
      item_at(0, {0, M_PI / 4, 0}, {0, 0, 400}, k),     // a vertical edge towards the camera, on column 320
      item_at(0, {0.4, 0.7, -0.2}, {-30, 20, 350}, k),  // a general pose
  };
  auto images = r.render(items, 640, 480);
  for (size_t n = 0; n < items.size(); ++n) {
    size_t mismatch = 0;
    double worst = 0;
    for (int y = 0; y < 480; ++y)
      for (int x = 0; x < 640; ++x) {
        size_t i = size_t(y) * 640 + size_t(x);
        double want = ray_cast_box(items[n].pose, k, 50, x, y);
        if ((want > 0) != (images[n].mask[i] > 0.5f)) {
          ++mismatch;
          continue;
        }
        if (want > 0) worst = std::max(worst, std::abs(images[n].depth[i] - want) / want);
      }
    // Pixels whose centre lies exactly on the silhouette may go either way in the ray cast; the rasterizer's
    // top-left rule picks one side.
    EXPECT_LE(mismatch, 700u) << "item " << n;
    EXPECT_LT(worst, 1e-4) << "item " << n;
  }
  // Edge-on top face: rows down to 239 belong to the front face; row 240 is its bottom edge (not owned) and the
  // top face has no area, so nothing is drawn there.
  for (int x = 0; x < 640; ++x) EXPECT_EQ(images[0].mask[240 * 640 + size_t(x)], 0.0f) << x;
  EXPECT_EQ(images[0].mask[239 * 640 + 320], 1.0f);
  // The two faces meeting on column 320: every covered row has column 320 covered (no crack), at the edge's depth.
  for (int y = 200; y < 280; ++y) {
    size_t i = size_t(y) * 640 + 320;
    ASSERT_EQ(images[1].mask[i], 1.0f) << y;
    EXPECT_NEAR(images[1].depth[i], 400 - 50 * std::sqrt(2.0), 1e-3) << y;
  }
}

TEST(Render, TriangleCrossingTheNearPlane) {
  // A floor triangle at y = 80 mm reaching from behind the camera to 3 m; near = 300 cuts the rows below ~395.
  Mesh floor;
  floor.name = "floor";
  floor.positions = {-800, 80, -300, 800, 80, -300, 0, 80, 3000};
  floor.indices = {0, 1, 2};
  RenderSettings s;
  s.near_mm = 300;
  Renderer r(device(), s);
  r.add_mesh(floor);
  const auto& k = kLinemod;
  auto images = r.render({item_at(0, {0, 0, 0}, {0, 0, 0})}, 640, 480);
  size_t mismatch = 0, covered = 0;
  double worst = 0;
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x) {
      size_t i = size_t(y) * 640 + size_t(x);
      double dx = (x - k.cx) / k.fx, dy = (y - k.cy) / k.fy;
      double want = 0;
      if (dy > 0) {
        double z = 80 / dy, X = z * dx;
        // Inside the triangle (-800,-300), (800,-300), (0,3000) of the xz plane.
        bool in = z >= -300 && X >= -800 + (z + 300) * 800 / 3300 && X <= 800 - (z + 300) * 800 / 3300;
        if (in && z >= s.near_mm && z <= s.far_mm) want = z;
      }
      if ((want > 0) != (images[0].mask[i] > 0.5f)) {
        ++mismatch;
        continue;
      }
      if (want > 0) ++covered, worst = std::max(worst, std::abs(images[0].depth[i] - want) / want);
    }
  EXPECT_GT(covered, 20000u);
  EXPECT_LT(double(mismatch) / (640 * 480), 1e-3);
  EXPECT_LT(worst, 1e-4);
  // Nothing in front of the near plane: the bottom rows are empty.
  for (int x = 0; x < 640; ++x) EXPECT_EQ(images[0].mask[479 * 640 + size_t(x)], 0.0f);
}

// A jittered, tilted grid whose cells are split into a lower and an upper triangle. Every shared edge joins a
// lower and an upper triangle, so rendering the two halves separately shows doubled pixels (in both) and dropped
// ones (in neither), including edges through pixel centres (some vertices sit on them).
TEST(Render, SharedEdgesAreNeitherDoubledNorDropped) {
  const int cells = 12;
  Rng rng(11, "grid");
  std::vector<float> grid;
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i) {
      bool border = i == 0 || j == 0 || i == cells || j == cells;
      double jx = border ? 0 : rng.uniform(-0.35, 0.35), jy = border ? 0 : rng.uniform(-0.35, 0.35);
      // Every third vertex at an exact pixel-centre position of the fronto-parallel camera below.
      double x = (i + jx) * 10 - 60, y = (j + jy) * 10 - 60;
      if ((i + j) % 3 == 0) x = std::round(x), y = std::round(y);
      grid.insert(grid.end(), {float(x), float(y), 0.0f});
    }
  Mesh lower, upper, both;
  for (Mesh* m : {&lower, &upper, &both}) m->positions = grid, m->name = "grid";
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i) {
      uint32_t a = uint32_t(j * (cells + 1) + i), b = a + 1, c = a + uint32_t(cells) + 1, d = c + 1;
      lower.indices.insert(lower.indices.end(), {a, b, c});
      upper.indices.insert(upper.indices.end(), {b, d, c});
    }
  both.indices = lower.indices;
  both.indices.insert(both.indices.end(), upper.indices.begin(), upper.indices.end());
  Renderer r(device());
  r.add_mesh(lower);
  r.add_mesh(upper);
  r.add_mesh(both);
  const CameraIntrinsics k{400, 400, 80, 60};  // 1 mm = 1 px at z = 400
  std::vector<RenderItem> items;
  for (int m = 0; m < 3; ++m) items.push_back(item_at(m, {0, 0, 0}, {0, 0, 400}, k));          // fronto-parallel
  for (int m = 0; m < 3; ++m) items.push_back(item_at(m, {0.5, -0.3, 0.1}, {3, -2, 420}, k));  // tilted
  auto im = r.render(items, 161, 121);
  for (int view = 0; view < 2; ++view) {
    const auto &lo = im[size_t(3 * view)], &up = im[size_t(3 * view + 1)], &all = im[size_t(3 * view + 2)];
    size_t doubled = 0, dropped = 0, covered = 0;
    for (size_t i = 0; i < lo.mask.size(); ++i) {
      bool a = lo.mask[i] > 0.5f, b = up.mask[i] > 0.5f;
      doubled += a && b;
      dropped += (a || b) != (all.mask[i] > 0.5f);
      covered += a || b;
    }
    EXPECT_EQ(doubled, 0u) << "view " << view;
    EXPECT_EQ(dropped, 0u) << "view " << view;
    EXPECT_GT(covered, 8000u) << "view " << view;
  }
  // Inside the fronto-parallel grid (x, y in [-60, 60] mm = pixels 20..140, 0..120) nothing is missing.
  for (int y = 1; y < 120; ++y)
    for (int x = 21; x < 140; ++x) ASSERT_EQ(im[2].mask[size_t(y) * 161 + size_t(x)], 1.0f) << x << "," << y;
  // And the float64 reference agrees on the full grid.
  ref::RenderImage want = ref::render(both, items[5].pose, item_camera(items[5], 161, 121), 161, 121);
  Comparison c = compare(im[5], want);
  EXPECT_LE(c.mask_mismatch, 2u) << describe(c);
  EXPECT_EQ(*std::max_element(want.coverage.begin(), want.coverage.end()), 1);
}

std::vector<RenderItem> sphere_items(int count, bool crop) {
  Rng rng(3, "poses");
  std::vector<RenderItem> items;
  for (int i = 0; i < count; ++i) {
    RenderItem it = item_at(0, {rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)},
                            {rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(450, 900)});
    if (crop) {
      // A window around the projected centre, about twice the object's size.
      double z = it.pose[11], u = kLinemod.fx * it.pose[3] / z + kLinemod.cx,
             v = kLinemod.fy * it.pose[7] / z + kLinemod.cy;
      double size = 2.2 * kLinemod.fx * 60 / z;
      it.crop = CropWindow{u - size / 2 + rng.uniform(-5, 5), v - size / 2, size, size * rng.uniform(0.8, 1.2)};
    }
    items.push_back(it);
  }
  return items;
}

TEST(Render, MatchesTheFloat64Reference) {
  Mesh sphere = make_bumpy_sphere(4, 60, 0.15, 7);  // 5120 triangles
  for (bool crop : {false, true}) {
    RenderSettings s;
    s.normals = true;
    Renderer r(device(), s);
    r.add_mesh(sphere);
    auto items = sphere_items(3, crop);
    int w = crop ? 112 : 320, h = crop ? 96 : 240;
    if (!crop)
      for (auto& it : items) it.intrinsics = {kLinemod.fx / 2, kLinemod.fy / 2, kLinemod.cx / 2, kLinemod.cy / 2};
    auto images = r.render(items, w, h);
    for (size_t n = 0; n < items.size(); ++n) {
      ref::RenderImage want =
          ref::render(sphere, items[n].pose, item_camera(items[n], w, h), w, h, reference_options(s));
      Comparison c = compare(images[n], want);
      SCOPED_TRACE(describe(c) + (crop ? " (crop)" : ""));
      EXPECT_GT(c.common, 1500u);
      EXPECT_LT(c.mask_mismatch_fraction(), 1e-3);
      EXPECT_LT(c.max_depth_rel, 1e-3);
      // Interior pixels where float32 and float64 pick neighbouring triangles still agree closely; allow a few.
      EXPECT_LE(c.rgb_off, c.common / 500 + 2);
      EXPECT_LE(c.xyz_off, c.common / 500 + 2);
      double worst_normal = 0;
      size_t hw = size_t(w) * size_t(h);
      for (size_t i = 0; i < hw; ++i)
        if (images[n].mask[i] > 0.5f && want.triangle[i] >= 0)
          for (size_t ch = 0; ch < 3; ++ch)
            worst_normal = std::max(worst_normal, std::abs(images[n].normals[ch * hw + i] - want.normals[ch * hw + i]));
      EXPECT_LT(worst_normal, 0.05);
    }
  }
}

TEST(Render, TwoPassFallbackEqualsAtomic64AndCulling) {
  Mesh sphere = make_bumpy_sphere(3, 60, 0.2, 5);
  RenderSettings s;
  s.big_triangle_area = 16;  // push many triangles through the tile pass too
  std::vector<std::vector<RenderedImage>> results;
  for (RasterPath path : {RasterPath::Atomic64, RasterPath::TwoPass32}) {
    for (bool cull : {false, true}) {
      s.path = path;
      s.cull_back_faces = cull;
      Renderer r(device(), s);
      r.add_mesh(sphere);
      results.push_back(r.render(sphere_items(2, true), 96, 80));
    }
  }
  // The sphere is closed: culling back faces changes nothing visible; both raster paths give the same bits.
  for (size_t v = 1; v < results.size(); ++v)
    for (size_t n = 0; n < 2; ++n) {
      EXPECT_EQ(results[v][n].depth, results[0][n].depth) << v;
      EXPECT_EQ(results[v][n].mask, results[0][n].mask) << v;
      EXPECT_EQ(results[v][n].rgb, results[0][n].rgb) << v;
    }
}

TEST(Render, NodeReplaysInACompiledStepWithFreshPoses) {
  auto dev = device();
  MeshLibrary lib;
  lib.add(make_bumpy_sphere(3, 50, 0.1, 1));
  lib.add(make_box(80, 60, 40));
  Graph g(dev);
  MeshTensors meshes = lib.to_graph(g);
  const int B = 4;
  Tensor ids = g.input("ids", {B}, DType::I32);
  Tensor base = g.input("poses", {B, 3, 4});
  // The poses the node sees are computed on the device: base + offset (a training step's perturbation).
  Tensor offset = g.input("offset", {B, 3, 4});
  Tensor poses = add(base, offset);
  Tensor k = g.input("k", {B, 4});
  RenderSettings s;
  s.items_per_image = 2;
  RenderTensors out = render(meshes, ids, poses, k, Tensor(), 128, 96, s);
  EXPECT_EQ(out.rgb.shape(), (Shape{2, 3, 96, 128}));
  for (Tensor t : {out.depth, out.mask, out.instances}) g.retain(t);
  CompiledStep step = g.compile();
  const CameraIntrinsics kk{300, 300, 64, 48};
  step.upload_int(ids, {0, 1, 1, -1});
  step.upload(k, std::vector<float>{300, 300, 64, 48, 300, 300, 64, 48, 300, 300, 64, 48, 300, 300, 64, 48});
  step.upload(offset, std::vector<float>(B * 12, 0.0f));
  Rng rng(9, "replay");
  for (int run = 0; run < 3; ++run) {
    std::vector<RenderItem> items;
    std::vector<float> pose_data;
    for (int b = 0; b < B; ++b) {
      items.push_back(
          item_at(b == 0 ? 0 : 1, {rng.uniform(-2, 2), rng.uniform(-2, 2), 0.3},
                  {(b % 2 ? 50.0 : -50.0) + rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(500, 700)}, kk));
      for (double v : items.back().pose) pose_data.push_back(float(v));
    }
    step.upload(base, pose_data);
    step.run();
    std::vector<float> depth = step.read(out.depth);
    std::vector<float> inst_bits = step.read(out.instances);
    // Image 0 holds the sphere (slot 0) and a box (slot 1); image 1 a box (slot 0) and nothing.
    for (int n = 0; n < 2; ++n) {
      std::vector<ref::RenderImage> want;
      for (int slot = 0; slot < 2; ++slot) {
        int b = 2 * n + slot;
        if (b == 3) continue;
        want.push_back(ref::render(lib.mesh(items[size_t(b)].mesh), items[size_t(b)].pose,
                                   item_camera(items[size_t(b)], 128, 96), 128, 96));
      }
      size_t mismatch = 0, pixels = 128 * 96;
      for (size_t i = 0; i < pixels; ++i) {
        // The nearer of the slots wins.
        int want_inst = 0;
        double want_depth = 0;
        for (size_t slot = 0; slot < want.size(); ++slot)
          if (want[slot].triangle[i] >= 0 && (want_inst == 0 || want[slot].depth[i] < want_depth))
            want_inst = int(slot) + 1, want_depth = want[slot].depth[i];
        int32_t got_inst;
        std::memcpy(&got_inst, &inst_bits[size_t(n) * pixels + i], 4);
        if (got_inst != want_inst) {
          ++mismatch;
          continue;
        }
        if (want_inst) {
          EXPECT_NEAR(depth[size_t(n) * pixels + i], want_depth, 1e-3 * want_depth);
        }
      }
      EXPECT_LT(double(mismatch) / pixels, 1e-3) << "run " << run << " image " << n;
    }
  }
}

TEST(Render, LargeTrianglesOverflowingTheListAreReported) {
  RenderSettings s;
  s.big_triangle_area = 4;
  s.big_triangle_capacity = 3;
  Renderer r(device(), s);
  r.add_mesh(make_box(100, 100, 100));
  expect_error(
      [&] {
        r.render({item_at(0, {0.3, 0.4, 0}, {0, 0, 400}, {100, 100, 32, 32})}, 64, 64);
      },
      {"big_triangle_capacity", "image 0"});
}

// Over a thousand triangles that each cover the whole image: more tile work than one lavapipe invocation may loop
// through. The renderer must say so rather than return a partial image.
TEST(Render, TilePassOverBudgetIsReported) {
  if (device()->profile().type != VK_PHYSICAL_DEVICE_TYPE_CPU) GTEST_SKIP() << "the loop cap is lavapipe's";
  Mesh layers;
  layers.name = "layers";
  for (uint32_t q = 0; q < 600; ++q) {
    float z = 500.0f + float(q);
    layers.positions.insert(layers.positions.end(), {-400, -400, z, 400, -400, z, 400, 400, z, -400, 400, z});
    layers.indices.insert(layers.indices.end(), {4 * q, 4 * q + 1, 4 * q + 2, 4 * q, 4 * q + 2, 4 * q + 3});
  }
  Renderer r(device());
  r.add_mesh(layers);
  expect_error(
      [&] {
        r.render({item_at(0, {0, 0, 0}, {0, 0, 0}, {100, 100, 64, 64})}, 128, 128);
      },
      {"image 0", "loop cap"});
}

TEST(Render, ArgumentErrorsNameTheProblem) {
  auto dev = device();
  MeshLibrary lib;
  lib.add(make_box(10, 10, 10));
  Graph g(dev);
  MeshTensors m = lib.to_graph(g);
  Tensor ids = g.input("ids", {2}, DType::I32);
  Tensor k = g.input("k", {2, 4});
  expect_error([&] { render(m, ids, g.input("bad_poses", {2, 12}), k, Tensor(), 64, 64); }, {"poses", "[2, 3, 4]"});
  expect_error([&] { render(m, ids, g.input("poses", {2, 3, 4}), k, Tensor(), 0, 64); }, {"output size"});
  RenderSettings three;
  three.items_per_image = 3;
  expect_error([&] { render(m, ids, g.find("poses"), k, Tensor(), 64, 64, three); }, {"2 items", "3 items"});
  Renderer r(dev);
  r.add_mesh(make_box(10, 10, 10));
  expect_error([&] { r.render({item_at(5, {0, 0, 0}, {0, 0, 100})}, 32, 32); }, {"mesh 5"});
}

// The attributes of 4.2 M vertices need 134 MB, more than lavapipe's 128 MiB binding: a clear error, no crash.
TEST(Render, MeshLargerThanOneBindingFailsClearly) {
  auto dev = device();
  uint64_t limit = dev->profile().max_storage_buffer_range;
  if (limit > (1ull << 30)) GTEST_SKIP() << "binding range " << limit << " too large to exceed cheaply";
  Mesh huge;
  huge.name = "huge_scan.ply";
  huge.positions.assign(size_t(limit / 32 + 1024) * 3, 0.0f);
  huge.indices = {0, 1, 2};
  MeshLibrary lib;
  lib.add(std::move(huge));
  Graph g(dev);
  expect_error([&] { lib.to_graph(g); }, {"huge_scan.ply", "maxStorageBufferRange", "vertex attributes"});
}

}  // namespace
}  // namespace vkp::test
