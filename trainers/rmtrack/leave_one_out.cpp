#include "trainers/rmtrack/leave_one_out.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "runtime/atomic_file.h"
#include "runtime/error.h"
#include "trainers/io/safetensors.h"
#include "trainers/rmtrack/data.h"

namespace vkp {

namespace {

namespace fs = std::filesystem;

// A checkpoint of exactly this run (same config, all steps done) is reused rather than trained again.
bool finished_checkpoint(const std::string& path, const RmtrackTrainConfig& c) {
  if (!fs::exists(path)) return false;
  const SafeTensorsFile file = SafeTensorsFile::read(path);
  auto config = file.metadata.find("config"), step = file.metadata.find("step");
  return config != file.metadata.end() && step != file.metadata.end() &&
         config->second == rmtrack_train_config_json(c) && step->second == std::to_string(c.steps);
}

std::string train_or_reuse(std::shared_ptr<Device> device, RmtrackTrainConfig c, const std::string& path,
                           const LeaveOneOutCallbacks& cb, const std::string& what) {
  c.checkpoint = path;
  if (finished_checkpoint(path, c)) {
    if (cb.log) cb.log(fmt::format("{}: reusing {}", what, path));
    return path;
  }
  if (cb.log) cb.log(fmt::format("{}: training on scenes {} ({} steps)", what, fmt::join(c.scenes, ","), c.steps));
  train_rmtrack(device, c, cb.train);
  return path;
}

}  // namespace

LeaveOneOutResult rmtrack_leave_one_out(std::shared_ptr<Device> device, const LeaveOneOutConfig& config,
                                        const LeaveOneOutCallbacks& cb) {
  const RmtrackTrainConfig& base = config.train;
  if (config.out_dir.empty()) fail("rmtrack leave-one-out: an output directory is needed (checkpoints, report)");
  fs::create_directories(config.out_dir);

  // Which objects each training scene shows, and the test scene of each object.
  std::map<int, std::set<int>> scene_objects;
  {
    RmtrackDataset train_data(
        {.root = base.dataset, .split = base.split, .scenes = base.scenes, .min_visib_fract = base.min_visib_fract});
    for (const RmtrackSample& s : train_data.samples()) scene_objects[s.scene_id].insert(s.obj_id);
  }
  std::map<int, int> test_scene_of;
  for (int scene : list_scenes(base.dataset, config.test_split)) {
    RmtrackDataset d({.root = base.dataset, .split = config.test_split, .scenes = {scene}, .min_visib_fract = 0.0});
    if (!d.samples().empty()) test_scene_of.emplace(d.samples().front().obj_id, scene);
  }
  std::vector<int> objects = config.objects;
  if (objects.empty())
    for (const auto& [obj, scene] : test_scene_of) objects.push_back(obj);
  if (objects.empty())
    fail("rmtrack leave-one-out: split '{}' of '{}' has no annotated scenes to track", config.test_split, base.dataset);
  for (int obj : objects)
    if (!test_scene_of.count(obj))
      fail("rmtrack leave-one-out: object {} has no scene in split '{}' of '{}'", obj, config.test_split, base.dataset);

  LeaveOneOutResult result;
  RmtrackTrainConfig all = base;
  for (const auto& [scene, objs] : scene_objects) all.scenes.push_back(scene);
  result.all_objects_weights =
      config.all_objects_weights.empty()
          ? train_or_reuse(device, all, (fs::path(config.out_dir) / "all_objects.safetensors").string(), cb,
                           "all objects")
          : config.all_objects_weights;

  for (int obj : objects) {
    LeaveOneOutObject o;
    o.obj_id = obj;
    o.test_scene = test_scene_of.at(obj);
    for (const auto& [scene, objs] : scene_objects)
      if (!objs.count(obj)) o.train_scenes.push_back(scene);
    if (o.train_scenes.empty())
      fail(
          "rmtrack leave-one-out: every training scene of '{}' shows object {}; nothing is left to train on "
          "without it",
          base.dataset, obj);
    RmtrackTrainConfig without = base;
    without.scenes = o.train_scenes;
    const std::string weights = train_or_reuse(
        device, without, (fs::path(config.out_dir) / fmt::format("without_obj_{}.safetensors", obj)).string(), cb,
        fmt::format("without object {}", obj));
    RmtrackDataset test(
        {.root = base.dataset, .split = config.test_split, .scenes = {o.test_scene}, .min_visib_fract = 0.0});
    if (cb.log) cb.log(fmt::format("object {}: tracking test scene {}", obj, o.test_scene));
    o.trained = track_rmtrack(device, result.all_objects_weights, test, obj, config.track);
    o.untrained = track_rmtrack(device, weights, test, obj, config.track);
    result.objects.push_back(std::move(o));
  }

  nlohmann::json report = nlohmann::json::array();
  for (const LeaveOneOutObject& o : result.objects) {
    nlohmann::json thresholds = nlohmann::json::array();
    for (double t : config.thresholds)
      thresholds.push_back({{"threshold", t},
                            {"trained", o.trained.accuracy(t)},
                            {"untrained", o.untrained.accuracy(t)},
                            {"initial_pose_held", o.trained.accuracy(t, true)}});
    report.push_back(
        {{"obj_id", o.obj_id},
         {"test_scene", o.test_scene},
         {"train_scenes_without", o.train_scenes},
         {"frames", o.trained.poses.size()},
         {"mean_add_m", {{"trained", o.trained.mean_error_m()}, {"untrained", o.untrained.mean_error_m()}}},
         {"accuracy", thresholds}});
  }
  const std::string path = (fs::path(config.out_dir) / "leave_one_out.json").string();
  write_file_atomically(path, report.dump(2) + "\n");
  return result;
}

std::string format_leave_one_out_table(const LeaveOneOutResult& r, const std::vector<double>& thresholds) {
  std::string out = fmt::format("{:<10}", "ADD(-S) <");
  for (const LeaveOneOutObject& o : r.objects) out += fmt::format(" {:>17}", fmt::format("obj {}", o.obj_id));
  out += fmt::format(" {:>17} {:>7}\n", "mean", "held");
  out += fmt::format("{:<10}", "");
  for (size_t i = 0; i <= r.objects.size(); ++i) out += fmt::format(" {:>8} {:>8}", "trained", "unseen");
  out += fmt::format(" {:>7}\n", "");
  for (double t : thresholds) {
    out += fmt::format("{:<10}", fmt::format("{:.2f}d", t));
    double trained = 0, untrained = 0, held = 0;
    const double n = double(r.objects.size());
    for (const LeaveOneOutObject& o : r.objects) {
      out += fmt::format(" {:>7.1f}% {:>7.1f}%", 100 * o.trained.accuracy(t), 100 * o.untrained.accuracy(t));
      trained += o.trained.accuracy(t) / n;
      untrained += o.untrained.accuracy(t) / n;
      held += o.trained.accuracy(t, true) / n;
    }
    out += fmt::format(" {:>7.1f}% {:>7.1f}% {:>6.1f}%\n", 100 * trained, 100 * untrained, 100 * held);
  }
  return out;
}

}  // namespace vkp
