#pragma once
// PNG plots of pose errors (the event-camera pose paper's figs. 5-6, PoseCNN's accuracy curves), drawn with OpenCV.
#include <string>
#include <vector>

namespace vkp::data {

struct PlotSeries {
  std::string label;
  std::vector<double> errors;  // non-finite values count as misses
};

// Accuracy (fraction of errors below the threshold) against the threshold, 0..max_threshold, one line per series.
void write_accuracy_curves_png(const std::string& path, const std::vector<PlotSeries>& series, double max_threshold,
                               const std::string& x_label, int width = 640, int height = 480);
// Histogram of finite values over [0, max_value] (values beyond go to the last bin), one colour per series.
void write_error_histogram_png(const std::string& path, const std::vector<PlotSeries>& series, double max_value,
                               int bins, const std::string& x_label, int width = 640, int height = 480);

}  // namespace vkp::data
