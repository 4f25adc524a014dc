// PoseReport as a paper-style text table and as JSON.
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "data/metrics.h"
#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp::metrics {

namespace {

using json = nlohmann::json;

struct Column {
  std::string header;
  std::function<double(const ObjectReport&)> value;
  double scale;  // 100 for rates printed as percentages
  int decimals;
};

std::vector<Column> columns_of(const EvalConfig& c) {
  const std::string rel = fmt::format("{:g}d", c.diameter_fraction);
  return {
      {"ADD(-S)<" + rel, [](const ObjectReport& o) { return o.add_s_accuracy; }, 100, 1},
      {"ADD<" + rel, [](const ObjectReport& o) { return o.add_accuracy; }, 100, 1},
      {"ADD-S<" + rel, [](const ObjectReport& o) { return o.adds_accuracy; }, 100, 1},
      {fmt::format("Proj2D<{:g}px", c.proj2d_threshold_px), [](const ObjectReport& o) { return o.proj2d_accuracy; },
       100, 1},
      {"AUC ADD", [](const ObjectReport& o) { return o.auc_add; }, 100, 1},
      {"AUC ADD-S", [](const ObjectReport& o) { return o.auc_adds; }, 100, 1},
      {"AUC ADD(-S)", [](const ObjectReport& o) { return o.auc_add_s; }, 100, 1},
      {fmt::format("{:g}cm{:g}deg", c.translation_threshold_m * 100, c.rotation_threshold_deg),
       [](const ObjectReport& o) { return o.accuracy_5cm5deg; }, 100, 1},
      {"t med (m)", [](const ObjectReport& o) { return o.translation_m.median; }, 1, 3},
      {"t mean (m)", [](const ObjectReport& o) { return o.translation_m.mean; }, 1, 3},
      {"R med (deg)", [](const ObjectReport& o) { return o.rotation_deg.median; }, 1, 2},
      {"R mean (deg)", [](const ObjectReport& o) { return o.rotation_deg.mean; }, 1, 2},
  };
}

json number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json row_json(const ObjectReport& o) {
  json j = {
      {"name", o.name},
      {"frames", o.frames},
      {"add_accuracy", number(o.add_accuracy)},
      {"adds_accuracy", number(o.adds_accuracy)},
      {"add_s_accuracy", number(o.add_s_accuracy)},
      {"proj2d_accuracy", number(o.proj2d_accuracy)},
      {"auc_add", number(o.auc_add)},
      {"auc_adds", number(o.auc_adds)},
      {"auc_add_s", number(o.auc_add_s)},
      {"accuracy_5cm5deg", number(o.accuracy_5cm5deg)},
      {"translation_error_m",
       {{"median", number(o.translation_m.median)},
        {"mean", number(o.translation_m.mean)},
        {"rms", number(o.translation_m.rms)}}},
      {"rotation_error_deg",
       {{"median", number(o.rotation_deg.median)}, {"mean", number(o.rotation_deg.mean)}, {"rms", number(o.rotation_deg.rms)}}},
      {"add_m", {{"median", number(o.add_m.median)}, {"mean", number(o.add_m.mean)}}}};
  if (o.name != "mean" && o.name != "all") {
    j["obj_id"] = o.obj_id;
    j["symmetric"] = o.symmetric;
  }
  return j;
}

}  // namespace

std::string PoseReport::table() const {
  std::vector<Column> columns;
  std::vector<const ObjectReport*> rows;
  for (const ObjectReport& o : objects) rows.push_back(&o);
  rows.push_back(&mean);
  rows.push_back(&all);
  for (Column& c : columns_of(config)) {
    bool any = false;
    for (const ObjectReport* r : rows) any = any || !std::isnan(c.value(*r));
    if (any) columns.push_back(std::move(c));
  }
  size_t name_width = 6;
  for (const ObjectReport* r : rows) name_width = std::max(name_width, r->name.size() + (r->symmetric ? 4 : 0));
  std::string out = fmt::format("{:<{}} {:>7}", "object", name_width, "frames");
  for (const Column& c : columns) out += fmt::format(" {:>{}}", c.header, std::max<size_t>(c.header.size(), 7));
  out += "\n";
  for (const ObjectReport* r : rows) {
    out += fmt::format("{:<{}} {:>7}", r->name + (r->symmetric ? " (s)" : ""), name_width, r->frames);
    for (const Column& c : columns) {
      const double v = c.value(*r);
      const std::string text = std::isnan(v) ? "-" : fmt::format("{:.{}f}", v * c.scale, c.decimals);
      out += fmt::format(" {:>{}}", text, std::max<size_t>(c.header.size(), 7));
    }
    out += "\n";
  }
  bool has_add = false, has_auc = false;
  for (const Column& c : columns) {
    has_add = has_add || c.header.find("ADD") != std::string::npos;
    has_auc = has_auc || c.header.find("AUC") != std::string::npos;
  }
  out += "rates in %; ";
  if (has_add) out += "ADD(-S) takes ADD-S for (s) objects; ";
  if (has_auc) out += fmt::format("AUC as PoseCNN over 0-{:g} cm; ", config.auc_max_m * 100);
  out +=
      "rotation error 2*acos(|<q,q^>|) = acos((tr(R^ R^T)-1)/2) in degrees; mean = mean of the object rows, "
      "all = every frame\n";
  return out;
}

std::string PoseReport::json() const {
  nlohmann::json j;
  j["config"] = {{"symmetric_obj_ids", config.symmetric_obj_ids},
                 {"symmetric_names", config.symmetric_names},
                 {"diameter_fraction", config.diameter_fraction},
                 {"proj2d_threshold_px", config.proj2d_threshold_px},
                 {"auc_max_m", config.auc_max_m},
                 {"translation_threshold_m", config.translation_threshold_m},
                 {"rotation_threshold_deg", config.rotation_threshold_deg},
                 {"rotation_error", "2*acos(|<q,q_hat>|) degrees"},
                 {"auc", "PoseCNN VOCap"}};
  j["objects"] = nlohmann::json::array();
  for (const ObjectReport& o : objects) j["objects"].push_back(row_json(o));
  j["mean"] = row_json(mean);
  j["all"] = row_json(all);
  return j.dump(2);
}

void PoseReport::write_json(const std::string& path) const {
  write_file_atomically(path, json() + "\n");
}

}  // namespace vkp::metrics
