#pragma once
// Hyper-parameter grids (the camera-pose CNN paper's section 3 chose its architecture this way) for any training
// command: a grid is a list of axes `key=v1,v2,...`, each key a long option of the command (`lr` -> `--lr`); every
// combination is one run of the command with those options added, and each run writes its final figures as a flat JSON
// object (the commands' `--metrics FILE`). `vkpose sweep` (sweep_command.cpp) runs the points, skipping those whose
// metrics file exists, so an interrupted sweep resumes where it stopped. Runs are ranked by a validation figure (val_*,
// from the validation split each trainer carves out of its training data), never by a test one (test_*).
#include <map>
#include <string>
#include <vector>

namespace vkp {

struct GridAxis {
  std::string key;
  std::vector<std::string> values;
};

// "lr=1e-3,1e-4" -> {lr, {1e-3, 1e-4}}; an Error names the malformed text (no '=', empty key or value, a key that
// is not a plain option name, a repeated value).
GridAxis parse_grid_axis(const std::string& text);
// Every combination, the last axis varying fastest; a key given twice is an Error.
std::vector<std::map<std::string, std::string>> expand_grid(const std::vector<GridAxis>& axes);
// A file name for a point: "batch-32_lr-1e-3" (characters other than [A-Za-z0-9.+-] become '_').
std::string grid_point_name(const std::map<std::string, std::string>& point);

// Final figures of a run: written to a temporary file and renamed, read back with errors that name the file.
void write_run_metrics(const std::string& path, const std::map<std::string, double>& metrics);
std::map<std::string, double> read_run_metrics(const std::string& path);

struct SweepRow {
  std::map<std::string, std::string> point;
  std::map<std::string, double> metrics;
};
// Refuses (an Error) to rank by a figure of the test split: the training commands name those test_*, and a sweep
// that picks its point by one selects on the data it then reports. Rank by a validation figure (val_*) or a
// training one, and read the test figures of the chosen point.
void check_sweep_metric(const std::string& metric);

// Rows sorted by `metric`, best first (lowest unless `maximize`); a row without the metric is an Error naming it.
// Columns: the grid keys, then `metric`, then the other metrics in name order.
std::string format_sweep_table(std::vector<SweepRow> rows, const std::string& metric, bool maximize);

}  // namespace vkp
