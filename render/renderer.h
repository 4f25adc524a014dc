#pragma once
// The offscreen renderer: meshes at 6D poses into RGB, depth, mask, object coordinates and normals, all in
// compute shaders on the training device (shaders/render/). Two ways in:
// - render(): a graph node. Its inputs (mesh ids, poses, intrinsics, crop windows) are graph tensors, host inputs
//   or computed on the device; its outputs are graph tensors, so it runs inside a compiled (recorded once,
//   replayed) step with fresh poses every replay. Depth, object coordinates, normals, colour and (with
//   antialiasing) the mask are differentiable with respect to the poses and intrinsics (docs/differentiable-rendering.md).
// - Renderer: a plain API for tools (host poses in, host images out), which compiles one step per batch shape.
//
// Conventions: OpenCV's camera frame (x right, y down, z forward), poses map model -> camera, translations and
// depths in millimetres (BOP), pixel centres at integer coordinates, images in NCHW.
#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "render/mesh.h"
#include "runtime/graph.h"

namespace vkp {

class CompiledStep;

enum class RasterPath {
  Auto,       // 64-bit atomics where the device has them, else the 32-bit two-pass fallback
  Atomic64,   // one atomicMin on (depth << 32 | triangle id) per pixel and triangle
  TwoPass32,  // nearest depth first, then the smallest id at that depth (no 64-bit atomics needed)
};

struct RenderSettings {
  float near_mm = 10.0f;
  float far_mm = 10000.0f;
  // Phong with the light at the camera: albedo * (ambient + diffuse * N.L) + specular * (R.V)^shininess.
  float ambient = 0.3f;
  float diffuse = 0.7f;
  float specular = 0.15f;
  float shininess = 20.0f;
  std::array<float, 3> background = {0.0f, 0.0f, 0.0f};
  std::array<float, 3> default_color = {0.8f, 0.8f, 0.8f};  // meshes without colours or texture
  bool cull_back_faces = false;  // only for closed meshes: counter-clockwise seen from outside is front
  bool normals = false;          // also output camera-frame normals
  bool instance_ids = false;     // also output the instance map (on by itself when items_per_image > 1)
  // Antialias the mask and the colour image at silhouette edges (Laine et al. 2020's analytic antialiasing): the
  // mask's gradient then moves the silhouette. Off, the mask is binary and has no gradient.
  bool antialias = false;
  // Items b = n * items_per_image + k all draw into image n (a scene of several objects); instance k + 1 marks
  // their pixels. Unused slots take mesh id -1.
  int items_per_image = 1;
  RasterPath path = RasterPath::Auto;
  // Triangles whose pixel box exceeds this (and those crossing the near plane) go to the tile pass; at most
  // `big_triangle_capacity` of them per image (beyond that they are dropped and counted in RenderTensors::stats,
  // and the Renderer fails).
  uint32_t big_triangle_area = 256;
  uint32_t big_triangle_capacity = 16000;
};

// Where a mesh library lives in one graph (constants, uploaded at compile).
struct MeshTensors {
  Tensor table, indices, positions, attributes, texels;
  Tensor corners;  // the positions again, three per triangle, for the raster pass
  // [triangles, 4] i32: the triangle of the same mesh across edge i (opposite corner i), matched by the corners'
  // positions; -1 on a boundary or where more than two triangles meet. For the silhouette edges.
  Tensor neighbours;
  // Optional [vertices of the library, 3] r g b per vertex, in the order of MeshLibrary::add (MeshLibrary::
  // vertex_colors gives starting values). Left invalid, each mesh shows its own colours or the default colour;
  // set, every mesh shows these instead, and with requires_grad (a parameter or a computed tensor) a loss on rgb
  // gets their gradient. Not with textured meshes in the library.
  Tensor colors;
  int mesh_count = 0;
  int64_t vertex_count = 0;
  uint32_t max_triangles = 0;
  bool textured = false;
};

// Meshes packed for the device: every array of every mesh in one binding each.
class MeshLibrary {
 public:
  int add(Mesh mesh);  // returns the mesh id
  int size() const { return int(meshes_.size()); }
  const Mesh& mesh(int id) const;
  uint32_t max_triangles() const;
  size_t vertex_count() const;  // over all meshes
  // Per vertex of the library (meshes in order), its colour or `fallback` where a mesh has none: the values
  // MeshTensors::colors starts from.
  std::vector<float> vertex_colors(const std::array<float, 3>& fallback) const;
  // Adds the library to `graph` as constants. Fails with a message naming the meshes when one array would not
  // fit in one storage binding (maxStorageBufferRange).
  MeshTensors to_graph(Graph& graph) const;

 private:
  std::vector<Mesh> meshes_;
};

// Gradients: with respect to `poses` (all 12 entries of [R | t], not only rotations) and `intrinsics`, from depth,
// xyz, normals and rgb (the surface seen at each pixel: its position, interpolated colour and normal, the shading)
// and, with settings.antialias, from the mask and rgb at silhouette edges; with respect to MeshTensors::colors
// from rgb (summed per vertex in 64-bit fixed point, so deterministic). Textured meshes pass the rgb's gradient
// through the bilinear lookup's derivative to the pose (the texels themselves get none); crops, mesh ids and mesh
// geometry get none.
struct RenderTensors {
  Tensor rgb;        // [N, 3, H, W] in [0, 1] (antialiased with settings.antialias)
  Tensor depth;      // [N, 1, H, W] camera z in mm, 0 where empty
  Tensor mask;       // [N, 1, H, W] 1 where an object is, else 0 (fractional at edges with settings.antialias)
  Tensor coverage;   // [N, 1, H, W] 1 where a triangle covers the pixel's centre, else 0; never antialiased, no gradient
  Tensor xyz;        // [N, 3, H, W] model-frame coordinates (mm) of the visible surface, 0 where empty
  Tensor normals;    // [N, 3, H, W] camera-frame unit normals facing the camera (when settings.normals)
  Tensor instances;  // [N, 1, H, W] i32: 0 empty, else slot + 1 (when instance ids are on)
  // [N, 4] u32: large triangles found (those past large_triangle_capacity were dropped), 1 where the tile pass ran
  // out of loop budget (lavapipe), covered pixels, and with antialiasing the pixels on an edge (else 0).
  Tensor stats;
  uint32_t large_triangle_capacity = 0;
};

// Empty when one render of width x height fits the renderer (each side 1..16384, the pixels one resolve dispatch
// covers), else why not: commands check their sizes with it before any work.
std::string render_size_problem(int width, int height);

// Renders B items into N = B / items_per_image images of width x height. mesh_ids [B] i32; poses [B, 3, 4]
// (R | t, model -> camera, mm); intrinsics [B, 4] (fx, fy, cx, cy of the full image); crops [B, 4] (x0, y0,
// width, height in full-image pixels: the window rendered zoomed to width x height, K adjusted) or an invalid
// Tensor for none.
RenderTensors render(const MeshTensors& meshes, Tensor mesh_ids, Tensor poses, Tensor intrinsics, Tensor crops,
                     int width, int height, const RenderSettings& settings = {});

// The plain API.
struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
};
struct CropWindow {
  double x0 = 0, y0 = 0, width = 0, height = 0;
};
struct RenderItem {
  int mesh = 0;                   // -1: nothing (an unused slot of a scene)
  std::array<double, 12> pose{};  // R row-major, then t (mm)
  CameraIntrinsics intrinsics;
  std::optional<CropWindow> crop;  // all items of one call either have a crop or none has
};
struct RenderedImage {
  int width = 0, height = 0;
  std::vector<float> rgb, depth, mask, xyz, normals;  // planar, as the tensors
  std::vector<int32_t> instances;
};

// The pose matrix of rotation R (row-major 3x3) and translation t (mm).
std::array<double, 12> make_pose(const std::array<double, 9>& rotation, const std::array<double, 3>& translation_mm);

class Renderer {
 public:
  explicit Renderer(std::shared_ptr<Device> device, RenderSettings settings = {});
  ~Renderer();
  int add_mesh(Mesh mesh);
  const MeshLibrary& meshes() const { return library_; }
  const RenderSettings& settings() const { return settings_; }
  // Renders items.size() / items_per_image images. The first call per (batch size, size, crop or not) compiles a
  // step; later ones upload poses and replay it.
  std::vector<RenderedImage> render(const std::vector<RenderItem>& items, int width, int height);

 private:
  struct Step;
  std::shared_ptr<Device> device_;
  RenderSettings settings_;
  MeshLibrary library_;
  std::map<std::tuple<size_t, int, int, bool>, std::unique_ptr<Step>> steps_;
};

}  // namespace vkp
