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
                  const std::function<void(const std::string&)>& progress, const std::string& depth_scene_dir) {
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
    for (const bop::GtInstance& g : first) {
      if (mesh_of.count(g.obj_id)) continue;
      const Mesh mesh = load_mesh(fmt::format("{}/obj_{:06d}.ply", models_dir, g.obj_id));
      mesh_of[g.obj_id] = scene_renderer.add_mesh(mesh);
      alone_renderer.add_mesh(mesh);
    }
    const int width = size.width, height = size.height;
    const size_t hw = size_t(width) * size_t(height);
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
      const RenderedImage scene = scene_renderer.render(items, width, height)[0];
      // Each object alone on the enlarged canvas, for its full silhouette (data/synth_gt_info.h).
      std::vector<RenderItem> canvas_items = items;
      for (RenderItem& item : canvas_items) item.intrinsics = synth::silhouette_canvas(k, width, height);
      const std::vector<RenderedImage> alone = alone_renderer.render(canvas_items, 3 * width, 3 * height);
      std::vector<bool> depth_valid(hw);
      if (depth_scene_dir.empty()) {
        for (size_t i = 0; i < hw; ++i) depth_valid[i] = scene.depth[i] > 0;
      } else {
        const std::string depth_file = bop::depth_path(depth_scene_dir, im_id);
        const data::ImageF32 depth_m = bop::read_depth(depth_file, camera->second.depth_scale);
        if (depth_m.width != width || depth_m.height != height)
          fail("{}: {}x{} pixels, but the labelled images have {}x{}", depth_file, depth_m.width, depth_m.height, width,
               height);
        for (size_t i = 0; i < hw; ++i) depth_valid[i] = depth_m.pixels[i] > 0;
      }
      for (size_t slot = 0; slot < instances.size(); ++slot) {
        const data::ImageU8 silhouette =
            mask_of(3 * width, 3 * height, [&](size_t i) { return alone[slot].mask[i] > 0.5f; });
        const data::ImageU8 mask_all = synth::image_part(silhouette, width, height);
        // Visible: this instance's pixels of the scene render, within its silhouette (synth_bop.cpp does the same).
        const data::ImageU8 mask_visib = mask_of(
            width, height, [&](size_t i) { return scene.instances[i] == int(slot) + 1 && mask_all.pixels[i] != 0; });
        bop::write_mask(bop::mask_path(out_dir, im_id, int(slot)), mask_all);
        bop::write_mask(bop::mask_visib_path(out_dir, im_id, int(slot)), mask_visib);
        infos[im_id].push_back(synth::gt_info_of_canvas(silhouette, mask_visib, depth_valid));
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
