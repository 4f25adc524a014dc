#pragma once
// RMTrack on objects it never saw (the RMTrack paper, section 4.5 and figure 5): for each object, a model trained on
// the scenes of every other object tracks the object's test sequence, next to a model trained on all objects. The
// result is accuracy against the ADD(-S) threshold for trained and untrained objects side by side.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "trainers/rmtrack/train.h"
#include "trainers/tracking/track.h"

namespace vkp {

class Device;

struct LeaveOneOutConfig {
  RmtrackTrainConfig train;  // dataset, split, model, schedule, perturbation; scenes and checkpoint are set per run
  std::string test_split = "test";
  std::vector<int> objects;         // held out in turn; empty: every object that has a test scene
  std::string all_objects_weights;  // a model trained on every object; empty: trained here
  // all_objects.safetensors, without_obj_<id>.safetensors (reused when their config and step match) and
  // leave_one_out.json.
  std::string out_dir;
  RmtrackTrackOptions track;
  std::vector<double> thresholds = {0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2};  // x diameter
};

struct LeaveOneOutObject {
  int obj_id = 0, test_scene = 0;
  std::vector<int> train_scenes;  // of the model that never saw the object
  RmtrackTrackResult trained, untrained;
};

struct LeaveOneOutResult {
  std::vector<LeaveOneOutObject> objects;
  std::string all_objects_weights;
};

struct LeaveOneOutCallbacks {
  std::function<void(const std::string& line)> log;  // which run starts, reuse of checkpoints, tracking
  RmtrackTrainCallbacks train;                       // progress of every training run
};

LeaveOneOutResult rmtrack_leave_one_out(std::shared_ptr<Device> device, const LeaveOneOutConfig& config,
                                        const LeaveOneOutCallbacks& callbacks = {});

// Rows: thresholds (fraction of the diameter); columns: each object trained / untrained, then the means.
std::string format_leave_one_out_table(const LeaveOneOutResult& result, const std::vector<double>& thresholds);

}  // namespace vkp
