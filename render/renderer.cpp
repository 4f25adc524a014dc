#include "render/renderer.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <unordered_map>

#include "layers/ops/op_support.h"
#include "runtime/device.h"
#include "runtime/kernels.h"
#include "runtime/memory.h"

namespace vkp {

using namespace ops;

namespace {

// Must match the push block in shaders/render/render_common.glsl.
struct RenderPush {
  uint32_t width, height;
  int32_t origin_x, origin_y;
  float near_mm, far_mm;
  uint32_t max_triangles, items_per_image, items, mesh_count, big_capacity;
  float ambient, diffuse, specular, shininess;
  float background[3];
  float default_color[3];
};
static_assert(sizeof(RenderPush) <= kMaxPushConstantBytes);

constexpr uint32_t kSetupWords = 32;       // sizeof(ItemSetup) / 4
constexpr uint32_t kTrianglesPerLane = 8;  // TRIANGLES_PER_LANE in raster.glsl
constexpr uint32_t kTile = 16;             // tile pass: 16 x 16 pixels (TILE in tiles.glsl)
constexpr uint32_t kMeshHasNormals = 1, kMeshHasColors = 2, kMeshHasTexture = 4;

std::vector<int32_t> as_ints(const std::vector<uint32_t>& v) {
  std::vector<int32_t> out(v.size());
  std::memcpy(out.data(), v.data(), v.size() * 4);
  return out;
}

// Per triangle, the triangle across each edge (edge i opposite corner i), matched by the corners' positions so that
// meshes with split vertices (seams of normals, colours or texture coordinates) still join; -1 on a boundary, on an
// edge of more than two triangles, and on degenerate edges.
std::vector<int32_t> edge_neighbours(const Mesh& m) {
  struct Key {
    std::array<uint32_t, 6> bits;
    bool operator==(const Key& o) const { return bits == o.bits; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      uint64_t h = 1469598103934665603ull;
      for (uint32_t b : k.bits) h = (h ^ b) * 1099511628211ull;
      return size_t(h);
    }
  };
  auto point = [&](uint32_t v) {
    std::array<uint32_t, 3> p;
    std::memcpy(p.data(), &m.positions[3 * size_t(v)], 12);
    return p;
  };
  const size_t T = m.triangle_count();
  std::vector<int32_t> out(4 * T, -1);
  // Edge -> the (3 triangle + edge) of its first two triangles, and how many it has.
  struct Sides {
    int64_t a = -1, b = -1;
    int count = 0;
  };
  std::unordered_map<Key, Sides, KeyHash> edges;
  edges.reserve(3 * T);
  for (size_t t = 0; t < T; ++t)
    for (int e = 0; e < 3; ++e) {
      auto a = point(m.indices[3 * t + size_t((e + 1) % 3)]), b = point(m.indices[3 * t + size_t((e + 2) % 3)]);
      if (a == b) continue;
      if (b < a) std::swap(a, b);
      Sides& sides = edges[Key{{a[0], a[1], a[2], b[0], b[1], b[2]}}];
      (sides.count == 0 ? sides.a : sides.b) = int64_t(3 * t) + e;
      ++sides.count;
    }
  for (const auto& [key, sides] : edges) {
    if (sides.count != 2) continue;
    out[size_t(4 * (sides.a / 3) + sides.a % 3)] = int32_t(sides.b / 3);
    out[size_t(4 * (sides.b / 3) + sides.b % 3)] = int32_t(sides.a / 3);
  }
  return out;
}

}  // namespace

int MeshLibrary::add(Mesh mesh) {
  mesh.validate();
  if (!mesh.uvs.empty() && mesh.texture.empty()) fail("mesh '{}' has texture coordinates but no texture", mesh.name);
  meshes_.push_back(std::move(mesh));
  return int(meshes_.size() - 1);
}

const Mesh& MeshLibrary::mesh(int id) const {
  if (id < 0 || id >= size()) fail("mesh library: no mesh {} (it holds {})", id, size());
  return meshes_[size_t(id)];
}

uint32_t MeshLibrary::max_triangles() const {
  size_t most = 0;
  for (const Mesh& m : meshes_) most = std::max(most, m.triangle_count());
  return uint32_t(most);
}

size_t MeshLibrary::vertex_count() const {
  size_t total = 0;
  for (const Mesh& m : meshes_) total += m.vertex_count();
  return total;
}

std::vector<float> MeshLibrary::vertex_colors(const std::array<float, 3>& fallback) const {
  std::vector<float> out;
  out.reserve(3 * vertex_count());
  for (const Mesh& m : meshes_) {
    if (!m.colors.empty()) {
      out.insert(out.end(), m.colors.begin(), m.colors.end());
      continue;
    }
    for (size_t v = 0; v < m.vertex_count(); ++v) out.insert(out.end(), fallback.begin(), fallback.end());
  }
  return out;
}

MeshTensors MeshLibrary::to_graph(Graph& graph) const {
  if (meshes_.empty()) fail("mesh library: add a mesh before rendering");
  uint64_t vertices = 0, triangles = 0, texels = 0;
  for (const Mesh& m : meshes_) {
    vertices += m.vertex_count();
    triangles += m.triangle_count();
    texels += m.texture.rgba.size();
  }
  // Each array is one storage binding; name the meshes when one would not fit.
  uint64_t limit = graph.device().profile().max_storage_buffer_range;
  auto check = [&](const char* what, uint64_t bytes) {
    if (bytes <= limit) return;
    std::string names;
    for (const Mesh& m : meshes_)
      names += fmt::format("{}'{}' ({} vertices, {} triangles)", names.empty() ? "" : ", ", m.name, m.vertex_count(),
                           m.triangle_count());
    fail(
        "mesh library: the {} need {:.1f} MiB in one storage binding, more than the {} MiB (maxStorageBufferRange) "
        "of '{}'; meshes: {}. Simplify the mesh or split it into several meshes rendered as one scene",
        what, bytes / 1048576.0, limit >> 20, graph.device().profile().name, names);
  };
  check("vertex positions", vertices * 16);
  check("vertex attributes", vertices * 32);
  check("triangle indices", triangles * 16);
  check("triangle neighbours", triangles * 16);
  check("triangle corners", triangles * 48);
  check("texture texels", texels * 4);
  if (triangles >= std::numeric_limits<uint32_t>::max() || vertices >= std::numeric_limits<uint32_t>::max())
    fail("mesh library: {} vertices and {} triangles exceed 32-bit indexing", vertices, triangles);

  std::vector<uint32_t> table, indices;
  std::vector<int32_t> neighbours;
  std::vector<float> positions, attributes, corners;
  std::vector<uint32_t> texel_data;
  table.reserve(meshes_.size() * 8);
  indices.reserve(triangles * 4);
  positions.reserve(vertices * 4);
  corners.reserve(triangles * 12);
  attributes.reserve(vertices * 8);
  bool textured = false;
  for (const Mesh& m : meshes_) {
    uint32_t first_vertex = uint32_t(positions.size() / 4);
    uint32_t flags = (m.normals.empty() ? 0 : kMeshHasNormals) | (m.colors.empty() ? 0 : kMeshHasColors) |
                     (m.texture.empty() ? 0 : kMeshHasTexture);
    textured = textured || !m.texture.empty();
    table.insert(table.end(),
                 {uint32_t(indices.size() / 4), uint32_t(m.triangle_count()), flags, uint32_t(texel_data.size()),
                  uint32_t(m.texture.width), uint32_t(m.texture.height), 0, 0});
    std::vector<int32_t> across = edge_neighbours(m);
    neighbours.insert(neighbours.end(), across.begin(), across.end());
    for (size_t t = 0; t < m.triangle_count(); ++t) {
      indices.insert(indices.end(), {first_vertex + m.indices[3 * t], first_vertex + m.indices[3 * t + 1],
                                     first_vertex + m.indices[3 * t + 2], 0u});
      for (int k = 0; k < 3; ++k) {
        const float* p = &m.positions[3 * m.indices[3 * t + size_t(k)]];
        corners.insert(corners.end(), {p[0], p[1], p[2], 0.0f});
      }
    }
    for (size_t v = 0; v < m.vertex_count(); ++v) {
      positions.insert(positions.end(), {m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2], 0.0f});
      float n[3] = {0, 0, 0}, c[3] = {0, 0, 0}, uv[2] = {0, 0};
      if (!m.normals.empty()) std::copy_n(&m.normals[3 * v], 3, n);
      if (!m.colors.empty()) std::copy_n(&m.colors[3 * v], 3, c);
      if (!m.uvs.empty()) std::copy_n(&m.uvs[2 * v], 2, uv);
      attributes.insert(attributes.end(), {n[0], n[1], n[2], c[0], c[1], c[2], uv[0], uv[1]});
    }
    texel_data.insert(texel_data.end(), m.texture.rgba.begin(), m.texture.rgba.end());
  }
  if (texel_data.empty()) texel_data.push_back(0);
  MeshTensors out;
  out.mesh_count = size();
  out.vertex_count = int64_t(vertices);
  out.max_triangles = max_triangles();
  out.textured = textured;
  out.table = graph.constant_int("render.mesh_table", {int64_t(meshes_.size()), 8}, as_ints(table));
  out.indices = graph.constant_int("render.indices", {int64_t(triangles), 4}, as_ints(indices));
  out.neighbours = graph.constant_int("render.neighbours", {int64_t(triangles), 4}, std::move(neighbours));
  out.positions = graph.constant("render.positions", {int64_t(vertices), 4}, std::move(positions));
  out.corners = graph.constant("render.corners", {int64_t(triangles), 12}, std::move(corners));
  out.attributes = graph.constant("render.attributes", {int64_t(vertices), 8}, std::move(attributes));
  out.texels = graph.constant_int("render.texels", {int64_t(texel_data.size())}, as_ints(texel_data));
  return out;
}

std::string render_size_problem(int width, int height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    return fmt::format("output size {}x{} is outside 1..16384", width, height);
  if ((uint64_t(width) * uint64_t(height) + 63) / 64 > 65535)
    return fmt::format("{}x{} pixels exceed the {} one resolve dispatch covers", width, height, 65535 * 64);
  return {};
}

namespace {

// Every argument against the renderer's limits (shapes, sizes, settings, what one dispatch and the triangle ids
// can address); errors name the tensor or setting.
void check_render_inputs(Graph& g, const MeshTensors& meshes, Tensor mesh_ids, Tensor poses, Tensor intrinsics,
                         Tensor crops, int width, int height, const RenderSettings& settings) {
  const char* op = "render";
  if (!meshes.table.valid() || &meshes.table.graph() != &g)
    fail("render: the mesh tensors belong to another graph (call MeshLibrary::to_graph on this one)");
  if (!mesh_ids.valid() || mesh_ids.rank() != 1 || mesh_ids.dtype() != DType::I32)
    fail("render: mesh ids must be an i32 tensor [B]{}",
         mesh_ids.valid() ? ", got '" + mesh_ids.name() + "' " + shape_str(mesh_ids.shape()) : "");
  const int64_t B = mesh_ids.dim(0);
  auto require = [&](const Tensor& t, const char* what, const Shape& shape) {
    if (!t.valid()) fail("render: no {} tensor given", what);
    require_f32(op, t);
    if (t.shape() != shape)
      fail("render: {} '{}' must have shape {} for {} items, has {}", what, t.name(), shape_str(shape), B,
           shape_str(t.shape()));
  };
  require(poses, "poses", {B, 3, 4});
  require(intrinsics, "intrinsics", {B, 4});
  if (crops.valid()) require(crops, "crop windows", {B, 4});
  if (const std::string problem = render_size_problem(width, height); !problem.empty()) fail("render: {}", problem);
  const int G = settings.items_per_image;
  if (G < 1 || B % G) fail("render: {} items do not fill whole images of {} items", B, G);
  if (!(settings.near_mm > 0.0f) || !(settings.far_mm > settings.near_mm))
    fail("render: near {} mm and far {} mm must satisfy 0 < near < far", settings.near_mm, settings.far_mm);
  if (settings.big_triangle_area < 1 || settings.big_triangle_area > 16384)
    fail("render: big_triangle_area {} is outside 1..16384 (pixels a raster lane walks by itself)",
         settings.big_triangle_area);
  const uint32_t max_t = std::max<uint32_t>(meshes.max_triangles, 1);
  // Triangle ids are slot << 24 | triangle (shaders/render/render_common.glsl); all ones means empty.
  if (max_t >= (1u << 24)) fail("render: a mesh of {} triangles exceeds the renderer's 16,777,215", max_t);
  if (G > 255) fail("render: {} items per image exceed the renderer's 255", G);

  if (B > 65535) fail("render: {} items exceed one dispatch", B);
  if (meshes.colors.valid()) {
    require_f32(op, meshes.colors);
    if (meshes.colors.shape() != Shape{meshes.vertex_count, 3})
      fail("render: vertex colours '{}' must have shape {} (the library's vertices, r g b), have {}",
           meshes.colors.name(), shape_str({meshes.vertex_count, 3}), shape_str(meshes.colors.shape()));
    if (meshes.textured)
      fail("render: vertex colours '{}' are given for a library with a textured mesh; textures and a colour tensor "
           "do not combine",
           meshes.colors.name());
  }
}

// The push constants every render kernel reads.
RenderPush render_push(const RenderSettings& settings, const MeshTensors& meshes, int width, int height, int64_t B,
                       uint32_t max_t, uint32_t capacity) {
  RenderPush push{};
  push.width = uint32_t(width);
  push.height = uint32_t(height);
  push.origin_x = width / 2;
  push.origin_y = height / 2;
  push.near_mm = settings.near_mm;
  push.far_mm = settings.far_mm;
  push.max_triangles = max_t;
  push.items_per_image = uint32_t(settings.items_per_image);
  push.items = uint32_t(B);
  push.mesh_count = uint32_t(meshes.mesh_count);
  push.big_capacity = capacity;
  push.ambient = settings.ambient;
  push.diffuse = settings.diffuse;
  push.specular = settings.specular;
  push.shininess = settings.shininess;
  std::copy(settings.background.begin(), settings.background.end(), push.background);
  std::copy(settings.default_color.begin(), settings.default_color.end(), push.default_color);
  return push;
}

}  // namespace

RenderTensors render(const MeshTensors& meshes, Tensor mesh_ids, Tensor poses, Tensor intrinsics, Tensor crops,
                     int width, int height, const RenderSettings& settings) {
  const char* op = "render";
  Graph& g = graph_of(op, {mesh_ids, poses, intrinsics, crops, meshes.table, meshes.colors});
  check_render_inputs(g, meshes, mesh_ids, poses, intrinsics, crops, width, height, settings);
  const int64_t B = mesh_ids.dim(0);
  const int G = settings.items_per_image;
  const int64_t N = B / G;
  const uint32_t max_t = std::max<uint32_t>(meshes.max_triangles, 1);
  const uint64_t hw = uint64_t(width) * uint64_t(height);

  const DeviceProfile& profile = g.device().profile();
  RasterPath path = settings.path;
  if (path == RasterPath::Auto) path = profile.int64_atomics ? RasterPath::Atomic64 : RasterPath::TwoPass32;
  if (path == RasterPath::Atomic64 && !profile.int64_atomics)
    fail("render: the 64-bit raster path needs shaderBufferInt64Atomics, which '{}' lacks; use RasterPath::TwoPass32",
         profile.name);
  const bool instances_on = settings.instance_ids || G > 1;

  const uint32_t capacity = uint32_t(
      std::clamp<uint64_t>(std::min<uint64_t>(uint64_t(G) * max_t, settings.big_triangle_capacity), 1, 0x7fffffff));
  const uint32_t tiles_x = (uint32_t(width) + kTile - 1) / kTile, tiles_y = (uint32_t(height) + kTile - 1) / kTile;

  const RenderPush push = render_push(settings, meshes, width, height, B, max_t, capacity);

  Tensor setup = g.temporary("render.setup", {B, kSetupWords}, DType::U32);
  // Keys: (id, depth bits) per pixel, padded to the clear kernel's whole grid (64 uvec4 per workgroup).
  // One clear lane per uvec4 of keys, and at least one per counter word.
  int64_t clear_lanes = std::max<int64_t>((N * int64_t(hw) * 2 + 3) / 4, N * 4);
  auto clear_groups = grid_1d((clear_lanes + 63) / 64, 1);
  int64_t key_words = int64_t(clear_groups[0]) * clear_groups[1] * 256;
  Tensor keys = g.temporary("render.keys", {key_words}, DType::U32);
  Tensor counters = g.temporary("render.stats", {N, 4}, DType::U32);
  Tensor big = g.temporary("render.large_triangles", {N * int64_t(capacity), 4}, DType::U32);

  RenderTensors result;
  result.rgb = g.temporary("render.rgb", {N, 3, height, width});
  result.depth = g.temporary("render.depth", {N, 1, height, width});
  result.mask = g.temporary("render.mask", {N, 1, height, width});
  result.xyz = g.temporary("render.xyz", {N, 3, height, width});
  result.normals = settings.normals ? g.temporary("render.normals", {N, 3, height, width}) : Tensor();
  result.instances = instances_on ? g.temporary("render.instances", {N, 1, height, width}, DType::I32) : Tensor();
  result.stats = counters;
  result.large_triangle_capacity = capacity;
  Tensor unused_normals = result.normals ? result.normals : g.temporary("render.normals_unused", {1});
  Tensor unused_instances =
      result.instances ? result.instances : g.temporary("render.instances_unused", {1}, DType::I32);

  Node n = make_node(
      "render.setup", "render/setup",
      {in(mesh_ids), in(poses), in(intrinsics), in(crops.valid() ? crops : intrinsics), in(meshes.table), out(setup)},
      grid_1d(B, 64), {crops.valid() ? 1u : 0u});
  n.set_push(push);
  g.dispatch(std::move(n));

  Node clear = make_node("render.clear", "render/clear", {out(keys), out(counters)}, clear_groups);
  clear.set_push(uint32_t(N * 4));
  g.dispatch(std::move(clear));

  const bool two_pass = path == RasterPath::TwoPass32;
  const std::string suffix = two_pass ? "32" : "64";
  const std::array<uint32_t, 3> raster_groups = {(max_t + 64 * kTrianglesPerLane - 1) / (64 * kTrianglesPerLane),
                                                 uint32_t(B), 1};
  // A few workgroups per image share each large triangle's tiles (see tiles.glsl).
  const uint32_t tile_workgroups = std::clamp<uint32_t>(tiles_x * tiles_y / 64, 2, 32);
  const std::array<uint32_t, 3> tile_groups = {tile_workgroups, uint32_t(N), 1};
  for (uint32_t pass = 0; pass < (two_pass ? 2u : 1u); ++pass) {
    std::vector<uint32_t> spec = {settings.big_triangle_area, settings.cull_back_faces ? 1u : 0u, pass};
    Binding list_access = pass == 0 ? inout(big) : in(big), count_access = pass == 0 ? inout(counters) : in(counters);
    Node raster =
        make_node("render.raster", "render/raster" + suffix,
                  {in(setup), in(meshes.corners), inout(keys), list_access, count_access}, raster_groups, spec);
    raster.set_push(push);
    g.dispatch(std::move(raster));
    Node tiles = make_node("render.tiles", "render/tiles" + suffix,
                           {in(setup), in(meshes.indices), in(meshes.positions), inout(keys), in(big), inout(counters)},
                           tile_groups, spec);
    tiles.set_push(push);
    g.dispatch(std::move(tiles));
  }

  // Resolve: empty-pixel values everywhere plus a list of the covered pixels, then shading over the lists.
  Tensor list = g.temporary("render.covered_pixels", {N * int64_t(hw)}, DType::U32);
  const uint32_t normals_on = settings.normals ? 1u : 0u, inst = instances_on ? 1u : 0u;
  // Four pixels a lane (vec4 stores) when the image allows it.
  const bool quads = hw % 4 == 0;
  const uint64_t lanes = quads ? hw / 4 : hw;
  Node listing = make_node("render.resolve_list", quads ? "render/resolve_list4" : "render/resolve_list",
                           {in(keys), out(list), inout(counters), out(result.rgb), out(result.depth), out(result.mask),
                            out(result.xyz), out(unused_normals), out(unused_instances)},
                           {uint32_t((lanes + 63) / 64), uint32_t(N), 1}, {normals_on, inst, 0u, lanes % 64 ? 1u : 0u});
  listing.set_push(push);
  g.dispatch(std::move(listing));
  const bool has_colors = meshes.colors.valid();
  const Tensor colors_or_any = has_colors ? meshes.colors : meshes.positions;  // bound, unread without colours
  // Up to 64 covered pixels a lane: few workgroups, since each runs at least one (masked) round on lavapipe.
  const uint32_t shading_groups = uint32_t(std::clamp<uint64_t>((hw + 4095) / 4096, 1, 65535));
  Node shade =
      make_node("render.shade", "render/resolve",
                {in(keys), in(setup), in(meshes.indices), in(meshes.positions), in(meshes.attributes),
                 in(meshes.texels), out(result.rgb), out(result.depth), out(result.mask), out(result.xyz),
                 out(unused_normals), out(unused_instances), in(list), in(counters), in(colors_or_any)},
                {shading_groups, uint32_t(N), 1},
                {normals_on, inst, meshes.textured ? 1u : 0u, 0u, G > 1 ? 1u : 0u, has_colors ? 1u : 0u});
  shade.set_push(push);
  g.dispatch(std::move(shade));

  const uint32_t has_crop = crops.valid() ? 1u : 0u;
  Tensor crop_or_any = crops.valid() ? crops : intrinsics;  // bound, unread without a crop
  const std::array<uint32_t, 3> pixel_groups = {uint32_t((hw + 63) / 64), uint32_t(N), 1};
  const Tensor raw_mask = result.mask, raw_rgb = result.rgb;
  result.coverage = g.view(raw_mask, raw_mask.shape());  // the same bytes, outside the gradient
  Tensor edge_pixels;  // with antialiasing: per image, the pixels with a neighbour showing another triangle
  if (settings.antialias) {
    Tensor mask = g.temporary("render.mask_antialiased", {N, 1, height, width});
    Tensor rgb = g.temporary("render.rgb_antialiased", {N, 3, height, width});
    edge_pixels = g.temporary("render.edge_pixels", {N * int64_t(hw)}, DType::U32);
    Node listing = make_node("render.edge_list", "render/edge_list",
                             {in(keys), out(edge_pixels), inout(counters), in(result.mask), in(result.rgb), out(mask),
                              out(rgb)},
                             pixel_groups);
    listing.set_push(push);
    g.dispatch(std::move(listing));
    Node aa = make_node("render.antialias", "render/antialias",
                        {in(keys), in(setup), in(meshes.indices), in(meshes.positions), in(meshes.neighbours),
                         in(intrinsics), in(crop_or_any), in(result.mask), in(result.rgb), inout(mask), inout(rgb),
                         in(edge_pixels), in(counters)},
                        {shading_groups, uint32_t(N), 1}, {has_crop});
    aa.set_push(push);
    g.dispatch(std::move(aa));
    result.mask = mask;
    result.rgb = rgb;
  }

  // The gradient (render/render_backward.comp): per-pixel contributions, then one sum per item and partial.
  std::vector<Tensor> outputs = {result.mask, result.depth, result.xyz, result.rgb};
  if (result.normals.valid()) outputs.push_back(result.normals);
  const bool antialias = settings.antialias;
  const Tensor colors = meshes.colors;
  g.record("render", {poses, intrinsics, colors}, outputs,
           [=, &g](const GradList& gy) -> GradList {
             const Tensor g_normals = gy.size() > 4 ? gy[4] : Tensor();
             if (gy[0].valid() && !antialias)
               fail(
                   "render: a loss depends on the mask, which has no gradient without RenderSettings::antialias "
                   "(a binary mask is flat almost everywhere)");
             // The pairs' work only where a loss reaches the antialiased mask or colour.
             const bool pairs = antialias && (gy[0].valid() || gy[3].valid());
             // One item per image: the kernels sum their contributions per workgroup (REDUCE in
             // render_backward.glsl). Scenes of several items keep a contribution per pixel with the item it
             // belongs to (its slot), summed per item by render/render_grad_sum.comp.
             const bool reduce = G == 1;
             const uint32_t parts = pairs ? 2 : 1;
             const uint64_t partial_bytes = uint64_t(N) * 48 * hw * 4;
             if (!reduce && partial_bytes > g.device().profile().max_storage_buffer_range)
               fail(
                   "render: the gradient of {} scenes of {} items in {}x{} needs {:.0f} MiB of per-pixel partials in "
                   "one binding, more than the {} MiB of '{}'; render fewer or smaller images per node",
                   N, G, width, height, partial_bytes / 1048576.0, g.device().profile().max_storage_buffer_range >> 20,
                   g.device().profile().name);
             Tensor partials = reduce ? g.temporary("render_backward.group_sums", {N, parts, shading_groups, 16})
                                      : g.temporary("render_backward.partials", {N, 3, 16, height, width});
             Tensor slots = reduce ? g.temporary("render_backward.no_slots", {1}, DType::I32)
                                   : g.temporary("render_backward.slots", {N, 3, height, width}, DType::I32);
             auto or_any = [&](const Tensor& t) { return t.valid() ? t : raw_mask; };
             // The colours' gradient where they require it and a loss reaches rgb (else it is zero).
             const bool colour_grad = has_colors && colors.requires_grad() && gy[3].valid();
             const std::vector<uint32_t> spec = {has_crop,
                                                 gy[0].valid() ? 1u : 0u,
                                                 gy[1].valid() ? 1u : 0u,
                                                 gy[2].valid() ? 1u : 0u,
                                                 gy[3].valid() ? 1u : 0u,
                                                 pairs ? 1u : 0u,
                                                 g_normals.valid() ? 1u : 0u,
                                                 has_colors ? 1u : 0u,
                                                 colour_grad ? 1u : 0u,
                                                 meshes.textured ? 1u : 0u,
                                                 reduce ? 1u : 0u,
                                                 parts};
             Tensor moved = pairs ? g.temporary("render_backward.rgb_grad_moved", {N, 3, height, width}) : raw_rgb;
             // The colour gradient's fixed-point words and the largest |dL/d rgb| (colour_fixed_point.glsl).
             const int64_t colour_values = colour_grad ? meshes.vertex_count * 3 : 1;
             Tensor accumulator = g.temporary("render_backward.colour_words", {colour_values, 2}, DType::U32);
             Tensor largest = g.temporary("render_backward.largest_rgb_grad", {1}, DType::U32);
             if (colour_grad) {
               Node clear = make_node("render_backward.colour_clear", "render/colour_grad_clear",
                                      {out(accumulator), out(largest)}, grid_1d(2 * colour_values, 64),
                                      {uint32_t(2 * colour_values)});
               g.dispatch(std::move(clear));
             }
             if (!reduce || colour_grad) {
               Node clear = make_node("render_backward.clear", "render/render_backward_clear",
                                      {out(slots), in(or_any(gy[3])), colour_grad ? inout(largest) : in(largest)},
                                      pixel_groups, {colour_grad ? 1u : 0u, reduce ? 0u : 1u});
               clear.set_push(push);
               g.dispatch(std::move(clear));
             }
             // The edge pixels' pass writes the pairs' partials and the moved colour gradient; the covered pixels'
             // pass reads that and adds the surface's partials and the colours' gradient.
             auto bindings = [&](bool edges) -> std::vector<Binding> {
               return {in(keys),           in(setup),         in(meshes.indices),
                       in(meshes.positions), in(meshes.neighbours), in(intrinsics),
                       in(crop_or_any),    in(raw_mask),      in(or_any(gy[0])),
                       in(or_any(gy[1])),  in(or_any(gy[2])),
                       edges || !pairs ? out(partials) : inout(partials),
                       reduce ? in(slots) : inout(slots), in(raw_rgb), in(or_any(gy[3])),
                       in(meshes.attributes), edges ? out(moved) : in(moved), in(edges ? edge_pixels : list),
                       in(counters),       in(or_any(g_normals)), in(colors_or_any),
                       edges || !colour_grad ? in(accumulator) : inout(accumulator), in(largest),
                       in(meshes.texels)};
             };
             if (pairs) {
               Node edges = make_node("render_backward.edges", "render/render_backward_edges", bindings(true),
                                      {shading_groups, uint32_t(N), 1}, spec);
               edges.set_push(push);
               g.dispatch(std::move(edges));
             }
             Node n = make_node("render_backward", "render/render_backward", bindings(false),
                                {shading_groups, uint32_t(N), 1}, spec);
             n.set_push(push);
             g.dispatch(std::move(n));
             Tensor pose_grad = g.temporary("render_backward.poses", {B, 3, 4});
             Tensor k_grad = g.temporary("render_backward.intrinsics", {B, 4});
             constexpr uint32_t kChunk = 4096;  // pixels a summing workgroup walks (CHUNK in render_grad_sum.comp)
             // Per item, the records render/render_grad_finish.comp adds up in order: the workgroups' sums, or
             // with a contribution per pixel the sums over chunks of pixels.
             uint32_t chunks = parts * shading_groups;
             Tensor chunk_sums = partials;
             if (!reduce) {
               chunks = uint32_t((hw + kChunk - 1) / kChunk);
               chunk_sums = g.temporary("render_backward.chunk_sums", {B, int64_t(chunks), 16});
               Node sum = make_node("render_backward.sum", "render/render_grad_sum",
                                    {in(partials), in(slots), out(chunk_sums)}, {chunks, uint32_t(B), 1}, {kChunk});
               sum.set_push(push);
               g.dispatch(std::move(sum));
             }
             Node finish = make_node("render_backward.finish", "render/render_grad_finish",
                                     {in(chunk_sums), in(crop_or_any), out(pose_grad), out(k_grad)},
                                     grid_1d(16 * B, 64), {has_crop, chunks});
             finish.set_push(push);
             g.dispatch(std::move(finish));
             Tensor colour_gradient;
             if (colour_grad) {
               colour_gradient = g.temporary("render_backward.colors", {meshes.vertex_count, 3});
               Node to_float = make_node("render_backward.colour_finish", "render/colour_grad_finish",
                                         {in(accumulator), in(largest), out(colour_gradient)},
                                         grid_1d(colour_values, 64), {uint32_t(colour_values)});
               to_float.set_push(push);
               g.dispatch(std::move(to_float));
             }
             return {poses.requires_grad() ? pose_grad : Tensor(), intrinsics.requires_grad() ? k_grad : Tensor(),
                     colour_gradient};
           });
  return result;
}

}  // namespace vkp
