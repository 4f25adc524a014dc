// BOP output of a labeling (label_output.h).
#include "label/label_output.h"

#include <filesystem>
#include <map>

#include "data/synth.h"
#include "data/synth_gt_info.h"
#include "render/renderer.h"
#include "runtime/error.h"

namespace vkp::label {

namespace {

data::ImageU8 mask_of(int width, int height, const std::function<bool(size_t)>& on) {
  data::ImageU8 m(width, height, 1);
  for (size_t i = 0; i < m.pixels.size(); ++i) m.pixels[i] = on(i) ? 255 : 0;
  return m;
}

}  // namespace

void write_labels(const std::string& out_dir, const bop::SceneGt& labels, const bop::SceneCamera& cameras,
                  LabelImageSize size, const std::string& models_dir, bool masks, std::shared_ptr<Device> device,
                  const std::function<void(const std::string&)>& progress) {
  std::filesystem::create_directories(out_dir);
  bop::SceneGtInfo infos;
  if (masks && !labels.empty()) {
    // Mesh ids by object id; scenes hold the same objects in every frame (the first frame's).
    const std::vector<bop::GtInstance>& first = labels.begin()->second;
    RenderSettings scene_settings;
    scene_settings.items_per_image = int(first.size());
    scene_settings.instance_ids = true;
    Renderer scene_renderer(device, scene_settings);
    Renderer alone_renderer(device, RenderSettings{});
    std::map<int, int> mesh_of;
    std::vector<Mesh> meshes;
    for (const bop::GtInstance& g : first) {
      if (mesh_of.count(g.obj_id)) continue;
      meshes.push_back(load_mesh(fmt::format("{}/obj_{:06d}.ply", models_dir, g.obj_id)));
      mesh_of[g.obj_id] = scene_renderer.add_mesh(meshes.back());
      alone_renderer.add_mesh(meshes.back());
    }
    size_t done = 0;
    for (const auto& [im_id, instances] : labels) {
      const auto camera = cameras.find(im_id);
      if (camera == cameras.end()) fail("{}: frame {} has no camera", out_dir, im_id);
      const Eigen::Matrix3d& K = camera->second.K;
      const CameraIntrinsics k{K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
      std::vector<RenderItem> items;
      for (const bop::GtInstance& g : instances) {
        RenderItem item;
        item.mesh = mesh_of.at(g.obj_id);
        item.pose = synth::render_pose(g.R_m2c, g.t_m2c_m * 1e3);
        item.intrinsics = k;
        items.push_back(item);
      }
      const RenderedImage scene = scene_renderer.render(items, size.width, size.height)[0];
      const std::vector<RenderedImage> alone = alone_renderer.render(items, size.width, size.height);
      for (size_t slot = 0; slot < instances.size(); ++slot) {
        const data::ImageU8 mask_all =
            mask_of(size.width, size.height, [&](size_t i) { return alone[slot].mask[i] > 0.5f; });
        const data::ImageU8 mask_visib =
            mask_of(size.width, size.height, [&](size_t i) { return scene.instances[i] == int(slot) + 1; });
        bop::write_mask(bop::mask_path(out_dir, im_id, int(slot)), mask_all);
        bop::write_mask(bop::mask_visib_path(out_dir, im_id, int(slot)), mask_visib);
        const bop::GtInstance& g = instances[slot];
        infos[im_id].push_back(
            synth::gt_info_of(mask_all, mask_visib,
                              synth::projected_box(meshes[size_t(mesh_of.at(g.obj_id))], g.R_m2c, g.t_m2c_m * 1e3, k)));
      }
      if (progress && (++done % 50 == 0 || done == labels.size()))
        progress(fmt::format("label: masks {}/{} frames", done, labels.size()));
    }
  }
  bop::Scene scene;
  scene.dir = out_dir;
  scene.gt = labels;
  for (const auto& [im_id, instances] : labels) {
    const auto camera = cameras.find(im_id);
    if (camera == cameras.end()) fail("{}: frame {} has no camera", out_dir, im_id);
    scene.camera[im_id] = camera->second;
  }
  scene.gt_info = infos;
  bop::write_scene(out_dir, scene);
}

}  // namespace vkp::label
