// The render node's gradient with respect to poses and intrinsics, in the op harness: forward against the float64
// scene reference (tests/reference/antialias_ref.h), gradients of sum(w * image) against its central finite
// differences. Odd image sizes, several images, two boxes occluding each other in one image, a crop window.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "op_harness.h"
#include "reference/antialias_ref.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "render_test_support.h"
#include "layers/ops/reduce.h"
#include "layers/optimizers.h"
#include "layers/ops/shape.h"
#include "layers/pose_geometry.h"
#include "runtime/error.h"
#include "runtime/parameters.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

enum class Output { Mask, Depth, Xyz, Rgb, Composite, Normals };

// The composite a render-and-compare loss compares: rgb - mask * 0.5, gradients reaching the render node from the
// mask and the colour at once.
constexpr double kCompositeGrey = 0.5;

const Mesh& box_mesh() {
  static const Mesh m = make_box(60, 40, 30);
  return m;
}

const Mesh& sphere_mesh() {
  static const Mesh m = make_bumpy_sphere(2, 30, 0.1, 7);
  return m;
}

// `m` with a 13 x 11 texture of smooth colour waves, mapped by a planar projection of its positions (texture
// coordinates beyond [0, 1] repeat): the texture's derivative moves the colour with the pose.
Mesh textured(Mesh m) {
  m.texture.width = 13;
  m.texture.height = 11;
  for (int y = 0; y < m.texture.height; ++y)
    for (int x = 0; x < m.texture.width; ++x) {
      auto channel = [&](double phase) { return uint32_t(127.5 + 100 * std::sin(0.9 * x + 1.3 * y + phase)); };
      m.texture.rgba.push_back(channel(0) | channel(2) << 8 | channel(4) << 16 | 255u << 24);
    }
  m.uvs.clear();
  for (size_t v = 0; v < m.vertex_count(); ++v) {
    const float* p = &m.positions[3 * v];
    m.uvs.push_back(0.5f + (p[0] + 0.7f * p[1]) / 45.0f);
    m.uvs.push_back(0.5f + (p[2] - 0.3f * p[1]) / 35.0f);
  }
  return m;
}

// An open mesh (boundary edges): a bent strip of four triangles.
const Mesh& strip_mesh() {
  static const Mesh m = [] {
    Mesh s;
    s.name = "strip";
    s.positions = {-30, -20, 0, -30, 20, 0, 0, -20, 10, 0, 20, 10, 30, -20, -5, 30, 20, -5};
    s.indices = {0, 2, 1, 1, 2, 3, 2, 4, 3, 3, 4, 5};
    return s;
  }();
  return m;
}

struct SceneCase {
  std::string name;
  Output output;
  int width, height;
  int items_per_image;
  std::vector<const Mesh*> meshes;                 // per item
  std::vector<std::array<double, 3>> axis_angles;  // per item
  std::vector<std::array<double, 3>> translations;
  bool crop = false;
  // The library's colours as an input (MeshTensors::colors, one mesh per case), checked like the pose.
  bool colours = false;
};

int colours_input(const SceneCase& c) { return c.crop ? 3 : 2; }

// Item b's intrinsics around (100, 100, 11.3, 8.4) and pose around its base, moved by the harness's draws so
// that every case's geometry is generic (no pixel centre on an edge); R need not stay a rotation.
void adjust(const SceneCase& c, int input, std::vector<float>& v) {
  const size_t B = c.meshes.size();
  if (input == 0) {
    for (size_t b = 0; b < B; ++b) {
      std::array<double, 9> r = rotation(c.axis_angles[b]);
      for (int row = 0; row < 3; ++row) {
        for (int col = 0; col < 3; ++col) {
          float& x = v[12 * b + size_t(4 * row + col)];
          x = float(r[size_t(3 * row + col)] + 0.01 * x);
        }
        float& t = v[12 * b + size_t(4 * row + 3)];
        t = float(c.translations[b][size_t(row)] + 2.0 * t);
      }
    }
  } else if (input == 1) {
    for (size_t b = 0; b < B; ++b) {
      const float base[4] = {100, 104, 11.3f, 8.4f};
      for (int j = 0; j < 4; ++j) v[4 * b + size_t(j)] = base[j] + (j < 2 ? 3.0f : 0.5f) * v[4 * b + size_t(j)];
    }
  } else if (c.colours && input == colours_input(c)) {  // colours in [0.15, 0.85]: no clamp nearby
    for (float& x : v) x = 0.5f + 0.35f * x;
  } else {  // crop windows: x0, y0 near the origin, 1.2x the output size
    for (size_t b = 0; b < B; ++b) {
      v[4 * b] = -1.5f + 0.3f * v[4 * b];
      v[4 * b + 1] = -0.8f + 0.3f * v[4 * b + 1];
      v[4 * b + 2] = 1.2f * float(c.width) + 0.5f * v[4 * b + 2];
      v[4 * b + 3] = 1.2f * float(c.height) + 0.5f * v[4 * b + 3];
    }
  }
}

Values scene_reference(const SceneCase& c, const std::vector<Values>& x) {
  const size_t B = c.meshes.size(), G = size_t(c.items_per_image);
  Values out;
  ref::RenderOptions options;
  if (c.colours) options.colors = &x[size_t(colours_input(c))];  // one mesh: the library's vertices are its
  for (size_t n = 0; n < B / G; ++n) {
    std::vector<ref::SceneItem> items(G);
    for (size_t k = 0; k < G; ++k) {
      size_t b = n * G + k;
      items[k].mesh = c.meshes[b];
      for (int j = 0; j < 12; ++j) items[k].pose[size_t(j)] = x[0][12 * b + size_t(j)];
      ref::RenderCamera cam{x[1][4 * b], x[1][4 * b + 1], x[1][4 * b + 2], x[1][4 * b + 3]};
      if (c.crop)
        cam = ref::crop_camera(cam, x[2][4 * b], x[2][4 * b + 1], x[2][4 * b + 2], x[2][4 * b + 3], c.width, c.height);
      items[k].k = cam;
    }
    ref::ScenePixels s = ref::rasterize_scene(items, c.width, c.height);
    Values image;
    if (c.output == Output::Normals) {  // one item per image; not antialiased
      image = ref::render(*items[0].mesh, items[0].pose, items[0].k, c.width, c.height, options).normals;
    } else if (c.output == Output::Rgb || c.output == Output::Composite) {  // one item per image: the single-mesh reference shades it
      ref::RenderImage shaded = ref::render(*items[0].mesh, items[0].pose, items[0].k, c.width, c.height, options);
      image = ref::antialiased(items, s, shaded.rgb, 3);
      if (c.output == Output::Composite) {
        Values mask = ref::antialiased_mask(items, s);
        for (size_t i = 0; i < image.size(); ++i) image[i] -= kCompositeGrey * mask[i % mask.size()];
      }
    } else {
      image = c.output == Output::Mask ? ref::antialiased_mask(items, s)
                                       : (c.output == Output::Depth ? s.depth : s.xyz);
    }
    out.insert(out.end(), image.begin(), image.end());
  }
  return out;
}

OpCase scene_case(const SceneCase& c) {
  const int64_t B = int64_t(c.meshes.size());
  OpCase op;
  op.name = "render/" + c.name;
  op.input_shapes = {{B, 3, 4}, {B, 4}};
  if (c.crop) {
    op.input_shapes.push_back({B, 4});
    op.no_grad = {2};
  }
  if (c.colours) op.input_shapes.push_back({int64_t(c.meshes[0]->vertex_count()), 3});
  op.build = [c, B](Graph& g, const std::vector<Tensor>& x) {
    MeshLibrary library;
    std::vector<int32_t> ids;
    std::vector<const Mesh*> added;
    for (const Mesh* m : c.meshes) {
      auto at = std::find(added.begin(), added.end(), m);
      if (at == added.end()) {
        library.add(*m);
        added.push_back(m);
        at = added.end() - 1;
      }
      ids.push_back(int32_t(at - added.begin()));
    }
    RenderSettings settings;
    settings.antialias = true;
    settings.items_per_image = c.items_per_image;
    settings.normals = c.output == Output::Normals;
    Tensor mesh_ids = g.constant_int("mesh_ids", {B}, ids);
    MeshTensors meshes = library.to_graph(g);
    if (c.colours) meshes.colors = x[size_t(colours_input(c))];
    RenderTensors r = render(meshes, mesh_ids, x[0], x[1], c.crop ? x[2] : Tensor(), c.width, c.height,
                             settings);
    switch (c.output) {
      case Output::Mask: return r.mask;
      case Output::Depth: return r.depth;
      case Output::Xyz: return r.xyz;
      case Output::Rgb: return r.rgb;
      case Output::Normals: return r.normals;
      case Output::Composite: {
        Tensor grey = g.constant("grey", {B, 3, c.height, c.width},
                                 std::vector<float>(size_t(B * 3 * c.height * c.width), float(kCompositeGrey)));
        return sub(r.rgb, mul(expand(r.mask, {B, 3, c.height, c.width}), grey));
      }
    }
    return Tensor();
  };
  // Normals do not depend on the intrinsics (only which triangle a pixel shows does): no gradient to check there.
  if (c.output == Output::Normals) op.no_grad.push_back(1);
  op.reference = [c](const std::vector<Values>& x) { return scene_reference(c, x); };
  op.adjust_input = [c](int i, std::vector<float>& v) { adjust(c, i, v); };
  op.forward_tolerance = 2e-4;
  op.fd_step = 1e-5;
  return op;
}

const std::vector<SceneCase>& scene_cases() {
  static const std::vector<SceneCase> cases = [] {
    const Mesh *box = &box_mesh(), *strip = &strip_mesh();
    std::vector<SceneCase> v;
    // Two images of the box, seen from two sides.
    for (Output o : {Output::Mask, Output::Depth, Output::Xyz}) {
      std::string what = o == Output::Mask ? "mask_antialiased" : (o == Output::Depth ? "depth" : "xyz");
      v.push_back({what + "/box_23x17_batch2", o, 23, 17, 1, {box, box}, {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}},
                   {{3, -2, 420}, {-4, 3, 380}}});
    }
    // The colour image: one colour per face, so blending across an edge inside the surface (not a silhouette)
    // would show.
    v.push_back({"rgb_antialiased/box_23x17_batch2", Output::Rgb, 23, 17, 1, {box, box},
                 {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}}, {{3, -2, 420}, {-4, 3, 380}}});
    // Interpolated normals and colours (a bumpy sphere of 320 triangles): shading varies inside each triangle.
    v.push_back({"rgb_antialiased/sphere_17x15", Output::Rgb, 17, 15, 1, {&sphere_mesh()}, {{0.2, -0.4, 0.3}},
                 {{1, -1, 350}}});
    // The colours as an input: their gradient through the shading and the edges' blending, per vertex (the
    // box's faces have vertices of their own), over two images of one mesh.
    v.push_back({"rgb_antialiased_colours/box_23x17_batch2", Output::Rgb, 23, 17, 1, {box, box},
                 {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}}, {{3, -2, 420}, {-4, 3, 380}}, false, true});
    v.push_back({"composite_colours/sphere_crop_17x15", Output::Composite, 17, 15, 1, {&sphere_mesh()},
                 {{0.2, -0.4, 0.3}}, {{1, -1, 350}}, true, true});
    // Textures: the colour's gradient through the bilinear lookup into the pose.
    static const Mesh textured_box = textured(box_mesh()), textured_sphere = textured(sphere_mesh());
    v.push_back({"rgb_antialiased_textured/box_23x17_batch2", Output::Rgb, 23, 17, 1, {&textured_box, &textured_box},
                 {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}}, {{3, -2, 420}, {-4, 3, 380}}});
    v.push_back({"composite_textured/sphere_crop_17x15", Output::Composite, 17, 15, 1, {&textured_sphere},
                 {{0.2, -0.4, 0.3}}, {{1, -1, 350}}, true});
    v.push_back({"composite/box_crop_23x17_batch2", Output::Composite, 23, 17, 1, {box, box},
                 {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}}, {{3, -2, 420}, {-4, 3, 380}}, true});
    // Normals: interpolated on the sphere, per face on the box (the rotation alone moves them there).
    v.push_back({"normals/sphere_17x15", Output::Normals, 17, 15, 1, {&sphere_mesh()}, {{0.2, -0.4, 0.3}},
                 {{1, -1, 350}}});
    v.push_back({"normals/box_23x17_batch2", Output::Normals, 23, 17, 1, {box, box},
                 {{0.4, 0.5, 0.2}, {-0.3, 0.9, -0.4}}, {{3, -2, 420}, {-4, 3, 380}}});
    // Two boxes in one image, the second partly behind the first.
    for (Output o : {Output::Mask, Output::Depth}) {
      std::string what = o == Output::Mask ? "mask_antialiased" : "depth";
      v.push_back({what + "/occluding_boxes_21x19", o, 21, 19, 2, {box, box}, {{0.3, -0.6, 0.1}, {0.7, 0.2, -0.5}},
                   {{-12, -3, 400}, {14, 6, 520}}});
    }
    // An open strip (boundary edges, folds facing both ways) through a crop window.
    v.push_back({"mask_antialiased/strip_crop_19x13", Output::Mask, 19, 13, 1, {strip}, {{0.9, 0.3, 0.2}},
                 {{2, 1, 300}}, true});
    return v;
  }();
  return cases;
}

}  // namespace

VKPOSE_OP_CASES(render_gradient) {
  std::vector<OpCase> out;
  for (const SceneCase& c : scene_cases()) out.push_back(scene_case(c));
  return out;
}

}  // namespace vkp::test

namespace vkp::test {
namespace {

// The gradient in a compiled step (memory planned, recorded once, replayed) equals the eager graph's.
std::vector<float> composite_loss_grad(bool compiled, const Mesh& mesh, const std::vector<float>& pose,
                                       const std::vector<float>& k, const std::vector<float>& crop, int S) {
  Graph g(device(), compiled ? Graph::Mode::Capture : Graph::Mode::Eager);
  MeshLibrary library;
  library.add(mesh);
  std::vector<float> t0 = {pose[3], pose[7], pose[11]};
  Tensor tp = compiled ? g.parameter("poses", {1, 3}, Init::from(t0)) : g.constant("poses", {1, 3}, t0, true);
  std::vector<float> r6 = {pose[0], pose[4], pose[8], pose[1], pose[5], pose[9]};
  Tensor rot = rotation_matrix_from_6d(g.constant("r6", {1, 6}, r6));
  Tensor poses = concat({rot, reshape(tp, {1, 3, 1})}, 2);
  Tensor intrinsics = g.constant("k", {1, 4}, k), crops = g.constant("crop", {1, 4}, crop);
  RenderSettings settings;
  settings.antialias = true;
  RenderTensors r = render(library.to_graph(g), g.constant_int("ids", {1}, {0}), poses, intrinsics, crops, S, S, settings);
  Tensor grey = g.constant("grey", {1, 3, S, S}, std::vector<float>(size_t(3 * S * S), 0.3f));
  Tensor diff = sub(r.rgb, mul(expand(r.mask, {1, 3, S, S}), grey));
  Tensor loss = mean(mul(diff, diff));
  g.backward(loss);
  if (!compiled) return g.read(g.grad(tp));
  CompiledStep step = g.compile();
  step.run();
  return g.parameters().read_grads(g.parameters().find("poses"));
}

TEST(RenderGradient, CompiledStepMatchesEager) {
  const Mesh mesh = make_bumpy_sphere(2, 30, 0.2, 3);
  std::array<double, 9> r = rotation({0.3, -0.5, 0.2});
  std::vector<float> pose = {float(r[0]), float(r[1]), float(r[2]), 4.0f, float(r[3]), float(r[4]), float(r[5]), -3.0f,
                             float(r[6]), float(r[7]), float(r[8]), 400.0f};
  const std::vector<float> k = {300, 300, 80, 60}, crop = {20, 10, 120, 110};
  std::vector<float> eager = composite_loss_grad(false, mesh, pose, k, crop, 33);
  std::vector<float> compiled = composite_loss_grad(true, mesh, pose, k, crop, 33);
  ASSERT_EQ(eager.size(), 3u);
  ASSERT_EQ(compiled.size(), 3u);
  double scale = 0;
  for (float v : eager) scale = std::max(scale, double(std::abs(v)));
  ASSERT_GT(scale, 0);
  for (size_t i = 0; i < 3; ++i) EXPECT_NEAR(compiled[i], eager[i], 1e-4 * scale) << "entry " << i;
}

}  // namespace
}  // namespace vkp::test

namespace vkp::test {
namespace {

// Three views of the bumpy sphere (its own colours vary per vertex), 40 x 40, the poses and intrinsics constant.
struct ColourScene {
  static constexpr int kViews = 3, kSize = 40;
  Mesh mesh = make_bumpy_sphere(2, 30, 0.1, 7);
  std::vector<float> poses, intrinsics;
  ColourScene() {
    const std::array<std::array<double, 3>, kViews> axis_angles = {{{0.2, -0.4, 0.3}, {0.1, 2.2, -0.2}, {1.6, 0.3, 0.4}}};
    for (const auto& aa : axis_angles) {
      std::array<double, 9> r = rotation(aa);
      for (int row = 0; row < 3; ++row) {
        for (int c = 0; c < 3; ++c) poses.push_back(float(r[size_t(3 * row + c)]));
        poses.push_back(row == 2 ? 160.0f : 0.0f);
      }
      intrinsics.insert(intrinsics.end(), {90, 90, 19.5, 19.5});
    }
  }
  // The rgb images with `colours` as MeshTensors::colors, in graph g.
  Tensor render_rgb(Graph& g, Tensor colours) const {
    MeshLibrary library;
    library.add(mesh);
    MeshTensors meshes = library.to_graph(g);
    meshes.colors = colours;
    RenderSettings settings;
    settings.antialias = true;
    return render(meshes, g.constant_int("ids", {kViews}, std::vector<int32_t>(kViews, 0)),
                  g.constant("poses", {kViews, 3, 4}, poses), g.constant("k", {kViews, 4}, intrinsics), Tensor(),
                  kSize, kSize, settings)
        .rgb;
  }
};

// The colours' gradient is summed in fixed point: every replay gives the same bits (a float atomic sum would not,
// pixels landing in another order), and a NaN in dL/d rgb comes out as NaN rather than as a number.
TEST(RenderGradient, ColourGradientIsTheSameEveryReplay) {
  const ColourScene scene;
  const int64_t V = int64_t(scene.mesh.vertex_count());
  Graph g(device(), Graph::Mode::Capture);
  Tensor colours = g.parameter("colours", {V, 3}, Init::constant(0.5f));
  Tensor rgb = scene.render_rgb(g, colours);
  Tensor target = g.input("target", rgb.shape());
  Tensor diff = sub(rgb, target);
  g.backward(mean(mul(diff, diff)));
  CompiledStep step = g.compile();
  const size_t n = size_t(rgb.numel());
  std::vector<float> noise(n);
  for (size_t i = 0; i < n; ++i) noise[i] = float((i * 7919 % 1000) / 1000.0);
  step.upload(target, noise);
  ParameterStore& store = g.parameters();
  const int index = store.find("colours");
  std::vector<std::vector<float>> grads;
  for (int run = 0; run < 3; ++run) {
    step.run();
    grads.push_back(store.read_grads(index));
  }
  double largest = 0;
  size_t nonzero = 0;
  for (float v : grads[0]) {
    largest = std::max(largest, double(std::abs(v)));
    nonzero += v != 0.0f;
  }
  EXPECT_GT(largest, 0.0);
  EXPECT_GT(nonzero, grads[0].size() / 2) << "most vertices are seen in one of the three views";
  for (int run = 1; run < 3; ++run)
    EXPECT_EQ(0, std::memcmp(grads[0].data(), grads[size_t(run)].data(), grads[0].size() * 4)) << "replay " << run;

  noise[n / 2] = std::numeric_limits<float>::quiet_NaN();
  step.upload(target, noise);
  step.run();
  for (float v : store.read_grads(index)) ASSERT_TRUE(std::isnan(v));
}

// The use the gradient is for: colours learned from images. Starting grey, Adam over MeshTensors::colors against
// renderings of the mesh's own colours recovers the colours of the vertices the views see.
TEST(RenderGradient, VertexColoursAreLearnedFromRenderings) {
  const ColourScene scene;
  const int64_t V = int64_t(scene.mesh.vertex_count());
  std::vector<float> targets;
  {
    Graph g(device(), Graph::Mode::Capture);
    Tensor rgb = scene.render_rgb(g, g.constant("true_colours", {V, 3}, scene.mesh.colors));
    g.retain(rgb);
    CompiledStep step = g.compile();
    step.run();
    targets = step.read(rgb);
  }
  Graph g(device(), Graph::Mode::Capture);
  Tensor colours = g.parameter("colours", {V, 3}, Init::constant(0.5f));
  Tensor rgb = scene.render_rgb(g, colours);
  Tensor diff = sub(rgb, g.constant("target", rgb.shape(), targets));
  Tensor loss = mean(mul(diff, diff));
  g.retain(loss);
  g.backward(loss);
  Optimizer adam(g, OptimizerConfig{.kind = OptimizerKind::Adam, .lr = 0.02});
  CompiledStep step = g.compile();
  ParameterStore& store = g.parameters();
  const int index = store.find("colours");
  step.run();
  const float first_loss = step.read(loss)[0];
  std::vector<float> first_grad = store.read_grads(index);
  float last_loss = first_loss;
  for (int i = 0; i < 150; ++i) {
    step.run();
    last_loss = step.read(loss)[0];
  }
  std::vector<float> learned = store.read_values(index);
  // Over the vertices the views see (those with a gradient at the start): the colour error before and after.
  double before = 0, after = 0;
  size_t seen = 0;
  for (size_t v = 0; v < size_t(V); ++v) {
    if (first_grad[3 * v] == 0 && first_grad[3 * v + 1] == 0 && first_grad[3 * v + 2] == 0) continue;
    ++seen;
    for (size_t c = 0; c < 3; ++c) {
      double truth = scene.mesh.colors[3 * v + c];
      before += (0.5 - truth) * (0.5 - truth);
      after += (learned[3 * v + c] - truth) * (learned[3 * v + c] - truth);
    }
  }
  ASSERT_GT(seen, size_t(V) / 2);
  before = std::sqrt(before / double(3 * seen));
  after = std::sqrt(after / double(3 * seen));
  RecordProperty("colour_rmse_before", std::to_string(before));
  RecordProperty("colour_rmse_after", std::to_string(after));
  EXPECT_LT(last_loss, 0.02f * first_loss) << "first " << first_loss;
  EXPECT_LT(after, 0.25 * before) << "colour RMSE over " << seen << " seen vertices, from " << before;
}

TEST(RenderGradient, ColourTensorErrorsNameTheProblem) {
  MeshLibrary lib;
  lib.add(make_box(10, 10, 10));
  Graph g(device());
  MeshTensors m = lib.to_graph(g);
  Tensor ids = g.input("ids", {1}, DType::I32), poses = g.input("poses", {1, 3, 4}), k = g.input("k", {1, 4});
  m.colors = g.input("my_colours", {int64_t(lib.vertex_count()) + 1, 3});
  expect_error([&] { render(m, ids, poses, k, Tensor(), 16, 16); }, {"my_colours", "[24, 3]"});
  m.colors = g.input("int_colours", {int64_t(lib.vertex_count()), 3}, DType::I32);
  expect_error([&] { render(m, ids, poses, k, Tensor(), 16, 16); }, {"int_colours"});
  Mesh quad;
  quad.name = "quad";
  quad.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  quad.indices = {0, 1, 2};
  quad.uvs = {0, 0, 1, 0, 0, 1};
  quad.texture.width = quad.texture.height = 1;
  quad.texture.rgba = {0xffffffffu};
  MeshLibrary textured;
  textured.add(quad);
  MeshTensors t = textured.to_graph(g);
  t.colors = g.input("quad_colours", {3, 3});
  expect_error([&] { render(t, ids, poses, k, Tensor(), 16, 16); }, {"quad_colours", "textured"});
}

}  // namespace
}  // namespace vkp::test
