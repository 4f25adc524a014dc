#include "data/event_image.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp::data {

using event_camera::Event;

namespace {

constexpr float kBackground = 0.5f;

void check_config(const EventImageConfig& c) {
  if (c.sensor_width <= 0 || c.sensor_height <= 0 || c.out_width <= 0 || c.out_height <= 0 || c.out_channels <= 0)
    vkp::fail("event image: sensor {}x{} and output {}x{}x{} must be positive", c.sensor_width, c.sensor_height,
              c.out_width, c.out_height, c.out_channels);
}

bool inside(const Event& e, const EventImageConfig& c) { return e.x < c.sensor_width && e.y < c.sensor_height; }

}  // namespace

ImageF32 event_image(const std::vector<Event>& events, const EventImageConfig& config) {
  check_config(config);
  ImageF32 image(config.sensor_width, config.sensor_height, 1, kBackground);
  for (size_t i = 0; i < events.size(); ++i) {
    const Event& e = events[i];
    if (!inside(e, config))
      vkp::fail("event image: event {} at ({}, {}) is outside the {}x{} sensor", i, e.x, e.y, config.sensor_width,
                config.sensor_height);
    image.at(e.x, e.y) = float(e.polarity);
  }
  return image;
}

ImageF32 resize_event_image(const ImageF32& sensor, const EventImageConfig& config) {
  check_config(config);
  if (sensor.channels != 1) vkp::fail("event image: resize expects 1 channel, got {}", sensor.channels);
  ImageF32 resized(config.out_width, config.out_height, 1);
  if (sensor.width == config.out_width && sensor.height == config.out_height) {
    resized.pixels = sensor.pixels;
  } else {
    const int interpolation = config.resize == EventImageConfig::Resize::Nearest ? cv::INTER_NEAREST
                              : config.resize == EventImageConfig::Resize::Area  ? cv::INTER_AREA
                                                                                 : cv::INTER_LINEAR;
    const cv::Mat src(sensor.height, sensor.width, CV_32FC1, const_cast<float*>(sensor.pixels.data()));
    cv::Mat dst(config.out_height, config.out_width, CV_32FC1, resized.pixels.data());
    cv::resize(src, dst, dst.size(), 0, 0, interpolation);
    if (dst.data != reinterpret_cast<uchar*>(resized.pixels.data())) vkp::fail("event image: resize reallocated");
  }
  if (config.out_channels == 1) return resized;
  ImageF32 out(config.out_width, config.out_height, config.out_channels);
  for (size_t p = 0; p < resized.pixels.size(); ++p)
    std::fill_n(out.pixels.data() + p * size_t(config.out_channels), config.out_channels, resized.pixels[p]);
  return out;
}

size_t for_each_event_image(const std::string& events_path, const std::vector<event_camera::StampedPose>& groundtruth,
                            const EventImageConfig& config,
                            const std::function<void(const EventImageSample&)>& on_image) {
  check_config(config);
  for (size_t k = 1; k < groundtruth.size(); ++k)
    if (groundtruth[k].t_s < groundtruth[k - 1].t_s)
      vkp::fail("event image: ground-truth timestamps go backwards at pose {} ({} after {})", k, groundtruth[k].t_s,
                groundtruth[k - 1].t_s);
  event_camera::EventReader reader(events_path);
  ImageF32 canvas(config.sensor_width, config.sensor_height, 1, kBackground);
  Event e;
  bool pending = reader.next(e);  // the first event not yet drawn
  if (!pending) vkp::fail("{}: no events (an empty file would make every event image blank)", reader.path());
  for (size_t k = 0; k < groundtruth.size(); ++k) {
    const event_camera::StampedPose& pose = groundtruth[k];
    EventImageSample sample;
    sample.index = k;
    sample.t_s = pose.t_s;
    for (; pending && e.t_s <= pose.t_s; pending = reader.next(e)) {
      if (!inside(e, config))
        vkp::fail("{}:{}: event at ({}, {}) is outside the {}x{} sensor", reader.path(), reader.line_number(), e.x, e.y,
                  config.sensor_width, config.sensor_height);
      canvas.at(e.x, e.y) = float(e.polarity);
      ++sample.event_count;
    }
    const Eigen::Quaterniond q = pose.q.normalized();
    sample.label = {float(pose.p_m.x()), float(pose.p_m.y()), float(pose.p_m.z()), float(q.x()),
                    float(q.y()),        float(q.z()),        float(q.w())};
    sample.image = resize_event_image(canvas, config);
    on_image(sample);
    std::fill(canvas.pixels.begin(), canvas.pixels.end(), kBackground);
  }
  return groundtruth.size();
}

namespace {

size_t train_count(size_t n, double train_fraction) {
  if (!(train_fraction >= 0 && train_fraction <= 1))
    vkp::fail("split: train fraction {} is not in [0, 1]", train_fraction);
  return std::min(n, size_t(std::llround(train_fraction * double(n))));
}

}  // namespace

Split random_split(size_t n, uint64_t seed, double train_fraction) {
  const size_t n_train = train_count(n, train_fraction);
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t(0));
  Rng rng(seed, "split");
  for (size_t i = n; i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);
  Split s;
  s.train.assign(order.begin(), order.begin() + std::ptrdiff_t(n_train));
  s.test.assign(order.begin() + std::ptrdiff_t(n_train), order.end());
  std::sort(s.train.begin(), s.train.end());
  std::sort(s.test.begin(), s.test.end());
  return s;
}

Split novel_split(size_t n, double train_fraction) {
  const size_t n_train = train_count(n, train_fraction);
  Split s;
  for (size_t i = 0; i < n; ++i) (i < n_train ? s.train : s.test).push_back(i);
  return s;
}

}  // namespace vkp::data
