#pragma once
// Writes a labeling in the BOP layout: scene_gt.json, scene_camera.json (with the recovered camera poses as
// R_w2c / t_w2c, the world being the first frame's camera), and, with masks, mask/, mask_visib/ and
// scene_gt_info.json rendered from the models. Every file is replaced atomically (data/text_io.h), masks before
// the JSON files that refer to them.
//
// scene_gt_info.json as the BOP toolkit's calc_gt_info.py computes it (data/synth_gt_info.h), as `vkpose synth bop`
// writes it: each labelled object is rendered alone on the enlarged canvas (3 width x 3 height, the principal point
// shifted by (width, height)) for its full silhouette, so an object cut by the image border has visib_fract < 1 and
// bbox_obj reaches outside the image. mask/ is that silhouette's image part; mask_visib/ the object's pixels of
// the render of all labelled objects together, within its silhouette. px_count_valid counts the silhouette's
// pixels where the sequence's depth image (depth/ of `depth_scene_dir`, read with each frame's depth_scale) has a
// measurement; with no `depth_scene_dir`, where the render of the labelled objects has depth.
#include <functional>
#include <memory>
#include <string>

#include "data/bop.h"

namespace vkp {
class Device;
}

namespace vkp::label {

struct LabelImageSize {
  int width = 0, height = 0;
};

void write_labels(const std::string& out_dir, const bop::SceneGt& labels, const bop::SceneCamera& cameras,
                  LabelImageSize size, const std::string& models_dir, bool masks, std::shared_ptr<Device> device,
                  const std::function<void(const std::string&)>& progress, const std::string& depth_scene_dir = {});

}  // namespace vkp::label
