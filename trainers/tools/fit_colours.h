#pragma once
// Per-vertex colours of an object model fitted to a dataset's frames through the differentiable renderer: the
// model rendered at each frame's ground-truth pose over a window around it, compared with the frame where the
// instance is visible (BOP's mask_visib, else everywhere the rendering covers), and Adam over
// MeshTensors::colors (render/renderer.h), every iteration one replay of one recorded step on the device. For
// models without colours (CAD models, scans without texture) that a render-and-compare tracker must match to
// real frames. The frames alternate between fitting and checking: the error on the check frames, before and
// after, says whether the colours hold beyond the frames they were fitted to.
#include <memory>
#include <vector>

#include "render/mesh.h"

namespace vkp {

class Device;
class RmtrackDataset;

struct FitColoursOptions {
  int frames = 64;          // at most this many instances of the object, spread evenly over the dataset's
  int iterations = 300;
  int batch = 8;            // frames per iteration
  double lr = 0.02;         // Adam's step on the colours
  int render_px = 96;       // the window's side in rendered pixels
  double window_scale = 1.2;  // the window's side: window_scale * fx * diameter / tz frame pixels
  bool from_grey = false;   // start every vertex at grey 0.5 (else from the model's colours, grey where it has none)
  uint64_t seed = 0;        // the order the fitting frames are visited in
  int progress_every = 50;  // print the loss every this many iterations (0: never)
};

struct FitColoursResult {
  Mesh mesh;                     // the model with the fitted colours, clamped to [0, 1]
  int fit_frames = 0, check_frames = 0;
  // Root mean square of the colour difference (0..1 per channel) over the check frames' compared pixels.
  double check_rms_before = 0, check_rms_after = 0;
  size_t check_pixels = 0;
  std::vector<float> losses;     // every iteration's fitting loss
};

FitColoursResult fit_vertex_colours(std::shared_ptr<Device> device, RmtrackDataset& data, int obj_id,
                                    const FitColoursOptions& options);

}  // namespace vkp
