// The plain renderer API: host items in, host images out, one compiled step per batch shape.
#include <cstring>

#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/step.h"

namespace vkp {

std::array<double, 12> make_pose(const std::array<double, 9>& rotation, const std::array<double, 3>& translation_mm) {
  std::array<double, 12> pose{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) pose[size_t(4 * r + c)] = rotation[size_t(3 * r + c)];
    pose[size_t(4 * r + 3)] = translation_mm[size_t(r)];
  }
  return pose;
}

struct Renderer::Step {
  std::unique_ptr<Graph> graph;
  std::unique_ptr<CompiledStep> step;
  Tensor mesh_ids, poses, intrinsics, crops;
  RenderTensors out;
};

Renderer::Renderer(std::shared_ptr<Device> device, RenderSettings settings)
    : device_(std::move(device)), settings_(settings) {}

Renderer::~Renderer() = default;

int Renderer::add_mesh(Mesh mesh) {
  steps_.clear();  // compiled steps hold the previous library as constants
  return library_.add(std::move(mesh));
}

std::vector<RenderedImage> Renderer::render(const std::vector<RenderItem>& items, int width, int height) {
  const size_t G = size_t(std::max(settings_.items_per_image, 1));
  if (items.empty() || items.size() % G)
    fail("Renderer::render: {} items do not fill whole images of {} items", items.size(), G);
  const bool has_crop = items[0].crop.has_value();
  for (size_t i = 0; i < items.size(); ++i) {
    const RenderItem& it = items[i];
    if (it.mesh < -1 || it.mesh >= library_.size())
      fail("Renderer::render: item {} names mesh {}, the library holds {}", i, it.mesh, library_.size());
    if (it.crop.has_value() != has_crop) fail("Renderer::render: item {} differs from item 0 in having a crop", i);
    if (!(it.intrinsics.fx > 0) || !(it.intrinsics.fy > 0))
      fail("Renderer::render: item {} has focal lengths {} and {}; both must be positive", i, it.intrinsics.fx,
           it.intrinsics.fy);
    if (has_crop && (!(it.crop->width > 0) || !(it.crop->height > 0)))
      fail("Renderer::render: item {} has a crop window of {}x{}", i, it.crop->width, it.crop->height);
  }
  const int64_t B = int64_t(items.size());
  auto key = std::make_tuple(items.size(), width, height, has_crop);
  auto found = steps_.find(key);
  if (found == steps_.end()) {
    auto s = std::make_unique<Step>();
    s->graph = std::make_unique<Graph>(device_);
    Graph& g = *s->graph;
    MeshTensors meshes = library_.to_graph(g);
    s->mesh_ids = g.input("mesh_ids", {B}, DType::I32);
    s->poses = g.input("poses", {B, 3, 4});
    s->intrinsics = g.input("intrinsics", {B, 4});
    if (has_crop) s->crops = g.input("crops", {B, 4});
    s->out = vkp::render(meshes, s->mesh_ids, s->poses, s->intrinsics, s->crops, width, height, settings_);
    for (Tensor t : {s->out.rgb, s->out.depth, s->out.mask, s->out.xyz, s->out.normals, s->out.instances, s->out.stats})
      if (t.valid()) g.retain(t);
    s->step = std::make_unique<CompiledStep>(g.compile());
    found = steps_.emplace(key, std::move(s)).first;
  }
  Step& s = *found->second;

  std::vector<int32_t> ids;
  std::vector<float> poses, intrinsics, crops;
  for (const RenderItem& it : items) {
    ids.push_back(it.mesh);
    for (double v : it.pose) poses.push_back(float(v));
    intrinsics.insert(intrinsics.end(), {float(it.intrinsics.fx), float(it.intrinsics.fy), float(it.intrinsics.cx),
                                         float(it.intrinsics.cy)});
    if (has_crop)
      crops.insert(crops.end(),
                   {float(it.crop->x0), float(it.crop->y0), float(it.crop->width), float(it.crop->height)});
  }
  s.step->upload_int(s.mesh_ids, ids);
  s.step->upload(s.poses, poses);
  s.step->upload(s.intrinsics, intrinsics);
  if (has_crop) s.step->upload(s.crops, crops);
  s.step->run();

  std::vector<float> stats = s.step->read(s.out.stats);
  const size_t N = items.size() / G;
  for (size_t n = 0; n < N; ++n) {
    uint32_t found;
    std::memcpy(&found, &stats[4 * n], 4);
    uint32_t dropped = found > s.out.large_triangle_capacity ? found - s.out.large_triangle_capacity : 0;
    uint32_t over_budget;
    std::memcpy(&over_budget, &stats[4 * n + 1], 4);
    if (over_budget)
      fail(
          "Renderer::render: image {} has more large-triangle tiles than one tile-pass workgroup may walk on this "
          "device (lavapipe's loop cap); lower RenderSettings::big_triangle_area or use a smaller image",
          n);
    if (dropped)
      fail(
          "Renderer::render: image {} had {} more triangles larger than {} pixels than the capacity of {}; raise "
          "RenderSettings::big_triangle_capacity or big_triangle_area",
          n, dropped, settings_.big_triangle_area, settings_.big_triangle_capacity);
  }
  auto planes = [&](Tensor t, size_t channels) {
    std::vector<std::vector<float>> per_image(N);
    if (!t.valid()) return per_image;
    std::vector<float> all = s.step->read(t);
    size_t count = channels * size_t(width) * size_t(height);
    for (size_t n = 0; n < N; ++n)
      per_image[n].assign(all.begin() + long(n * count), all.begin() + long((n + 1) * count));
    return per_image;
  };
  auto rgb = planes(s.out.rgb, 3), depth = planes(s.out.depth, 1), mask = planes(s.out.mask, 1),
       xyz = planes(s.out.xyz, 3), normals = planes(s.out.normals, 3), instances = planes(s.out.instances, 1);
  std::vector<RenderedImage> images(N);
  for (size_t n = 0; n < N; ++n) {
    RenderedImage& im = images[n];
    im.width = width;
    im.height = height;
    im.rgb = std::move(rgb[n]);
    im.depth = std::move(depth[n]);
    im.mask = std::move(mask[n]);
    im.xyz = std::move(xyz[n]);
    im.normals = std::move(normals[n]);
    if (!instances[n].empty()) {
      im.instances.resize(instances[n].size());
      std::memcpy(im.instances.data(), instances[n].data(), instances[n].size() * 4);
    }
  }
  return images;
}

}  // namespace vkp
