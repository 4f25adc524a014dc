// Mesh loading through assimp (PLY ascii and binary with colours and normals, OBJ with a texture), the files it
// must refuse, the generators, and a textured mesh rendered against the float64 reference.
#include "render/mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "render/renderer.h"
#include "render_test_support.h"
#include "test_support.h"

namespace vkp::test {
namespace {

class MeshFiles : public TempDirTest {};

void expect_same_geometry(const Mesh& got, const Mesh& want, double tol) {
  ASSERT_EQ(got.vertex_count(), want.vertex_count());
  ASSERT_EQ(got.indices, want.indices);
  for (size_t i = 0; i < want.positions.size(); ++i) ASSERT_NEAR(got.positions[i], want.positions[i], tol) << i;
}

TEST_F(MeshFiles, PlyAsciiAndBinaryKeepColoursAndNormals) {
  Mesh sphere = make_bumpy_sphere(2, 80, 0.1, 3);
  for (bool binary : {false, true}) {
    std::string file = path(binary ? "binary.ply" : "ascii.ply");
    save_ply(sphere, file, binary);
    Mesh m = load_mesh(file);
    SCOPED_TRACE(file);
    expect_same_geometry(m, sphere, binary ? 0.0 : 1e-3);
    ASSERT_EQ(m.normals.size(), sphere.normals.size());
    ASSERT_EQ(m.colors.size(), sphere.colors.size());
    for (size_t i = 0; i < sphere.normals.size(); ++i) ASSERT_NEAR(m.normals[i], sphere.normals[i], 1e-3);
    // Colours travel as bytes: within half a step of 1/255.
    for (size_t i = 0; i < sphere.colors.size(); ++i) ASSERT_NEAR(m.colors[i], sphere.colors[i], 0.5 / 255 + 1e-6);
  }
}

Mesh textured_quad() {
  Mesh m;
  m.name = "textured quad";
  m.positions = {-50, -50, 0, 50, -50, 0, 50, 50, 0, -50, 50, 0};
  m.uvs = {0, 0, 1, 0, 1, 1, 0, 1};
  m.indices = {0, 1, 2, 0, 2, 3};
  m.texture.width = 5;
  m.texture.height = 4;
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 5; ++x)
      m.texture.rgba.push_back(uint32_t(40 * x + 30) | uint32_t(60 * y + 10) << 8 |
                               uint32_t((x + y) % 2 ? 220 : 20) << 16 | 0xff000000u);
  return m;
}

TEST_F(MeshFiles, ObjWithTexture) {
  Mesh quad = textured_quad();
  save_obj(quad, path("quad.obj"));
  Mesh m = load_mesh(path("quad.obj"));
  ASSERT_EQ(m.triangle_count(), 2u);
  ASSERT_EQ(m.uvs.size(), 2 * m.vertex_count());
  EXPECT_EQ(m.texture.width, 5);
  EXPECT_EQ(m.texture.height, 4);
  EXPECT_EQ(m.texture.rgba, quad.texture.rgba);
  // Every loaded vertex keeps its uv (assimp may reorder vertices).
  for (size_t v = 0; v < m.vertex_count(); ++v) {
    EXPECT_NEAR(m.uvs[2 * v], (m.positions[3 * v] + 50) / 100, 1e-6);
    EXPECT_NEAR(m.uvs[2 * v + 1], (m.positions[3 * v + 1] + 50) / 100, 1e-6);
  }
}

TEST_F(MeshFiles, RefusesFilesItCannotUse) {
  expect_error([&] { load_mesh(path("missing.ply")); }, {"missing.ply", "no such file"});
  { std::ofstream(path("empty.ply")); }
  expect_error([&] { load_mesh(path("empty.ply")); }, {"empty.ply", "empty"});
  {
    std::ofstream out(path("points.ply"));
    out << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
           "end_header\n0 0 0\n1 0 0\n0 1 0\n";
  }
  expect_error([&] { load_mesh(path("points.ply")); }, {"points.ply"});
  {
    std::ofstream out(path("garbage.obj"));
    out << "this is not a mesh\n";
  }
  expect_error([&] { load_mesh(path("garbage.obj")); }, {"garbage.obj"});
  save_obj(textured_quad(), path("lost.obj"));
  std::filesystem::remove(path("lost_texture.png"));
  expect_error([&] { load_mesh(path("lost.obj")); }, {"lost.obj", "texture", "lost_texture.png"});
  save_obj(textured_quad(), path("broken.obj"));
  { std::ofstream(path("broken_texture.png")) << "not a png"; }
  expect_error([&] { load_mesh(path("broken.obj")); }, {"broken.obj", "texture"});
}

TEST(MeshGenerators, SphereIsClosedAndOutwardAndBoxIsExact) {
  Mesh s = make_bumpy_sphere(5, 100, 0.1, 1);
  EXPECT_EQ(s.triangle_count(), 20480u);
  EXPECT_EQ(s.vertex_count(), 10242u);
  // Counter-clockwise seen from outside: every face normal points away from the centre.
  for (size_t t = 0; t < s.triangle_count(); ++t) {
    const float *a = &s.positions[3 * s.indices[3 * t]], *b = &s.positions[3 * s.indices[3 * t + 1]],
                *c = &s.positions[3 * s.indices[3 * t + 2]];
    ref::Vec3 n = ref::cross({double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]},
                             {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]});
    ASSERT_GT(ref::dot(n, {a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]}), 0) << t;
  }
  Mesh box = make_box(10, 20, 30);
  EXPECT_EQ(box.triangle_count(), 12u);
  EXPECT_NEAR(box.bounding_radius(), std::sqrt(25 + 100 + 225.0), 1e-9);
  for (size_t t = 0; t < box.triangle_count(); ++t) {
    const float *a = &box.positions[3 * box.indices[3 * t]], *b = &box.positions[3 * box.indices[3 * t + 1]],
                *c = &box.positions[3 * box.indices[3 * t + 2]];
    ref::Vec3 n = ref::cross({double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]},
                             {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]});
    ASSERT_GT(ref::dot(n, {a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]}), 0) << t;
  }
}

TEST_F(MeshFiles, TexturedObjRendersLikeTheReference) {
  save_obj(textured_quad(), path("quad.obj"));
  Mesh m = load_mesh(path("quad.obj"));
  RenderSettings s;
  Renderer r(device(), s);
  r.add_mesh(m);
  RenderItem it;
  it.pose = make_pose(rotation({0.3, -0.4, 0.2}), {5, -3, 260});
  it.intrinsics = {300, 300, 63.5, 47.5};
  auto images = r.render({it}, 128, 96);
  ref::RenderImage want = ref::render(m, it.pose, item_camera(it, 128, 96), 128, 96, reference_options(s));
  Comparison c = compare(images[0], want);
  EXPECT_GT(c.common, 3000u) << describe(c);
  EXPECT_LT(c.mask_mismatch_fraction(), 1e-3) << describe(c);
  EXPECT_LT(c.max_depth_rel, 1e-4) << describe(c);
  EXPECT_EQ(c.rgb_off, 0u) << describe(c);
}

}  // namespace
}  // namespace vkp::test
