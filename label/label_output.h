#pragma once
// Writes a labeling in the BOP layout: scene_gt.json, scene_camera.json (with the recovered camera poses as
// R_w2c / t_w2c, the world being the first frame's camera), and, with masks, mask/, mask_visib/ and
// scene_gt_info.json rendered from the models. Every file is replaced atomically (data/text_io.h), masks before
// the JSON files that refer to them.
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
                  const std::function<void(const std::string&)>& progress);

}  // namespace vkp::label
