#include "trainers/tools/sweep.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp {

namespace {

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(s);
  while (std::getline(in, item, sep)) out.push_back(item);
  if (!s.empty() && s.back() == sep) out.push_back("");
  return out;
}

bool plain_option_name(const std::string& key) {
  if (key.empty() || key.front() == '-') return false;
  return std::all_of(key.begin(), key.end(),
                     [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_'; });
}

}  // namespace

GridAxis parse_grid_axis(const std::string& text) {
  const size_t eq = text.find('=');
  if (eq == std::string::npos) fail("sweep: grid axis '{}' is not key=value1,value2,...", text);
  GridAxis axis;
  axis.key = text.substr(0, eq);
  if (!plain_option_name(axis.key))
    fail("sweep: grid axis '{}': '{}' is not an option name (letters, digits, '-', '_'; no leading '-')", text,
         axis.key);
  axis.values = split(text.substr(eq + 1), ',');
  if (axis.values.empty()) fail("sweep: grid axis '{}' has no values", text);
  std::set<std::string> seen;
  for (const std::string& v : axis.values) {
    if (v.empty()) fail("sweep: grid axis '{}' has an empty value", text);
    if (!seen.insert(v).second) fail("sweep: grid axis '{}' repeats the value '{}'", text, v);
  }
  return axis;
}

std::vector<std::map<std::string, std::string>> expand_grid(const std::vector<GridAxis>& axes) {
  std::set<std::string> keys;
  for (const GridAxis& a : axes)
    if (!keys.insert(a.key).second) fail("sweep: the grid gives '{}' twice", a.key);
  std::vector<std::map<std::string, std::string>> points = {{}};
  for (const GridAxis& a : axes) {
    std::vector<std::map<std::string, std::string>> next;
    for (const auto& p : points)
      for (const std::string& v : a.values) {
        auto q = p;
        q[a.key] = v;
        next.push_back(std::move(q));
      }
    points = std::move(next);
  }
  return points;
}

std::string grid_point_name(const std::map<std::string, std::string>& point) {
  std::string name;
  for (const auto& [k, v] : point) {
    if (!name.empty()) name += '_';
    name += k + "-" + v;
  }
  for (char& c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '+' || c == '-' || c == '_')) c = '_';
  return name.empty() ? "default" : name;
}

void write_run_metrics(const std::string& path, const std::map<std::string, double>& metrics) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, v] : metrics) j[k] = std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  write_file_atomically(path, j.dump(2) + "\n");
}

std::map<std::string, double> read_run_metrics(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail("metrics: cannot open '{}'", path);
  const nlohmann::json j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || !j.is_object()) fail("metrics: '{}' is not a JSON object", path);
  std::map<std::string, double> out;
  for (const auto& [k, v] : j.items()) {
    if (v.is_number())
      out[k] = v.get<double>();
    else if (v.is_null())
      out[k] = std::nan("");
    else
      fail("metrics: '{}': '{}' is not a number", path, k);
  }
  return out;
}

void check_sweep_metric(const std::string& metric) {
  if (metric.starts_with("test_"))
    fail(
        "sweep: --metric {} is a test-split figure; ranking by it selects the point on the test split. Rank by a "
        "validation figure ({}) and read the chosen run's test figures",
        metric, "val_" + metric.substr(5));
}

std::string format_sweep_table(std::vector<SweepRow> rows, const std::string& metric, bool maximize) {
  check_sweep_metric(metric);
  for (const SweepRow& r : rows)
    if (!r.metrics.count(metric))
      fail("sweep: the run {} reported no '{}' (it has: {})", grid_point_name(r.point), metric, [&] {
        std::string names;
        for (const auto& [k, v] : r.metrics) names += (names.empty() ? "" : ", ") + k;
        return names;
      }());
  // NaN (a diverged run) sorts last either way.
  std::stable_sort(rows.begin(), rows.end(), [&](const SweepRow& a, const SweepRow& b) {
    const double x = a.metrics.at(metric), y = b.metrics.at(metric);
    if (std::isnan(x) || std::isnan(y)) return !std::isnan(x) && std::isnan(y);
    return maximize ? x > y : x < y;
  });
  std::vector<std::string> keys, others;
  if (!rows.empty()) {
    for (const auto& [k, v] : rows.front().point) keys.push_back(k);
    std::set<std::string> names;
    for (const SweepRow& r : rows)
      for (const auto& [k, v] : r.metrics)
        if (k != metric) names.insert(k);
    others.assign(names.begin(), names.end());
  }
  // Each column as wide as its header (at least 12 for grid values, 14 for figures).
  const std::string metric_header = metric + (maximize ? " (max)" : " (min)");
  auto width = [](const std::string& header, size_t least) { return std::max(header.size(), least); };
  std::string out = fmt::format("{:>4}", "rank");
  for (const std::string& k : keys) out += fmt::format(" {:>{}}", k, width(k, 12));
  out += fmt::format(" {:>{}}", metric_header, width(metric_header, 14));
  for (const std::string& k : others) out += fmt::format(" {:>{}}", k, width(k, 14));
  out += "\n";
  for (size_t i = 0; i < rows.size(); ++i) {
    out += fmt::format("{:>4}", i + 1);
    for (const std::string& k : keys) out += fmt::format(" {:>{}}", rows[i].point.at(k), width(k, 12));
    out += fmt::format(" {:>{}.6g}", rows[i].metrics.at(metric), width(metric_header, 14));
    for (const std::string& k : others) {
      auto it = rows[i].metrics.find(k);
      out += it == rows[i].metrics.end() ? fmt::format(" {:>{}}", "-", width(k, 14))
                                         : fmt::format(" {:>{}.6g}", it->second, width(k, 14));
    }
    out += "\n";
  }
  return out;
}

}  // namespace vkp
