#include "data/plots.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "runtime/error.h"

namespace vkp::data {

namespace {

const cv::Scalar kColours[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                               {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127}};  // BGR

// The plot area inside margins, mapping data (x in [0, x_max], y in [0, y_max]) to pixels.
struct Frame {
  int left = 70, right, top = 20, bottom;
  double x_max, y_max;
  Frame(int w, int h, double xm, double ym) : right(w - 20), bottom(h - 50), x_max(xm), y_max(ym) {}
  cv::Point at(double x, double y) const {
    return {left + int(std::lround((right - left) * std::clamp(x / x_max, 0.0, 1.0))),
            bottom - int(std::lround((bottom - top) * std::clamp(y / y_max, 0.0, 1.0)))};
  }
};

void check(const std::string& path, const std::vector<PlotSeries>& series, double max, int width, int height) {
  if (series.empty()) vkp::fail("{}: nothing to plot", path);
  if (!(max > 0) || !std::isfinite(max)) vkp::fail("{}: plot range {} must be positive", path, max);
  if (width < 200 || height < 150) vkp::fail("{}: plot size {}x{} is below 200x150", path, width, height);
}

void axes(cv::Mat& image, const Frame& f, const std::string& x_label, const std::string& y_label, bool y_percent) {
  const cv::Scalar black(0, 0, 0), grid(225, 225, 225);
  for (int i = 0; i <= 5; ++i) {
    const double x = f.x_max * i / 5, y = f.y_max * i / 5;
    cv::line(image, f.at(x, 0), f.at(x, f.y_max), grid, 1);
    cv::line(image, f.at(0, y), f.at(f.x_max, y), grid, 1);
    cv::putText(image, cv::format("%g", x), f.at(x, 0) + cv::Point(-12, 18), cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1,
                cv::LINE_AA);
    const std::string y_text =
        y_percent ? cv::format("%d%%", int(std::lround(100 * y / f.y_max))) : cv::format("%g", y);
    cv::putText(image, y_text, f.at(0, y) + cv::Point(-45, 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
  }
  cv::rectangle(image, f.at(0, f.y_max), f.at(f.x_max, 0), black, 1);
  cv::putText(image, x_label, cv::Point((f.left + f.right) / 2 - 4 * int(x_label.size()), f.bottom + 40),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1, cv::LINE_AA);
  cv::putText(image, y_label, cv::Point(5, f.top - 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv::LINE_AA);
}

void legend(cv::Mat& image, const Frame& f, const std::vector<PlotSeries>& series) {
  for (size_t i = 0; i < series.size(); ++i) {
    const cv::Point p(f.right - 170, f.top + 18 + 18 * int(i));
    cv::line(image, p, p + cv::Point(20, 0), kColours[i % std::size(kColours)], 2, cv::LINE_AA);
    cv::putText(image, series[i].label, p + cv::Point(26, 4), cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
}

void save(const std::string& path, const cv::Mat& image) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  if (!cv::imwrite(path, image)) vkp::fail("{}: cannot write the plot", path);
}

}  // namespace

void write_accuracy_curves_png(const std::string& path, const std::vector<PlotSeries>& series, double max_threshold,
                               const std::string& x_label, int width, int height) {
  check(path, series, max_threshold, width, height);
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const Frame f(width, height, max_threshold, 1.0);
  axes(image, f, x_label, "accuracy", true);
  for (size_t s = 0; s < series.size(); ++s) {
    std::vector<double> e = series[s].errors;
    std::sort(e.begin(), e.end());  // NaN-free after the filter below; inf sorts last
    e.erase(std::remove_if(e.begin(), e.end(), [](double v) { return std::isnan(v); }), e.end());
    const double n = double(series[s].errors.size());
    std::vector<cv::Point> line;
    const int steps = f.right - f.left;
    for (int i = 0; i <= steps; ++i) {
      const double threshold = max_threshold * i / steps;
      const double below = double(std::lower_bound(e.begin(), e.end(), threshold) - e.begin());
      line.push_back(f.at(threshold, n > 0 ? below / n : 0));
    }
    cv::polylines(image, line, false, kColours[s % std::size(kColours)], 2, cv::LINE_AA);
  }
  legend(image, f, series);
  save(path, image);
}

void write_error_histogram_png(const std::string& path, const std::vector<PlotSeries>& series, double max_value,
                               int bins, const std::string& x_label, int width, int height) {
  check(path, series, max_value, width, height);
  if (bins < 1) vkp::fail("{}: {} histogram bins", path, bins);
  std::vector<std::vector<double>> counts(series.size(), std::vector<double>(size_t(bins), 0));
  double highest = 0;
  for (size_t s = 0; s < series.size(); ++s) {
    for (double v : series[s].errors) {
      if (!std::isfinite(v)) continue;
      const int b = std::clamp(int(v / max_value * bins), 0, bins - 1);
      highest = std::max(highest, ++counts[s][size_t(b)]);
    }
  }
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const Frame f(width, height, max_value, std::max(1.0, highest));
  axes(image, f, x_label, "count", false);
  const double bin_width = max_value / bins, bar = bin_width / double(series.size());
  for (size_t s = 0; s < series.size(); ++s)
    for (int b = 0; b < bins; ++b) {
      if (counts[s][size_t(b)] == 0) continue;
      const double x0 = b * bin_width + bar * double(s);
      cv::rectangle(image, f.at(x0, counts[s][size_t(b)]), f.at(x0 + bar, 0) - cv::Point(1, 0),
                    kColours[s % std::size(kColours)], cv::FILLED);
    }
  legend(image, f, series);
  save(path, image);
}

}  // namespace vkp::data
