#pragma once
// The Event Camera Dataset (Mueggler et al. 2017, DAVIS240C 240x180), one directory per sequence:
//   events.txt       timestamp x y polarity             (polarity 1 = brighter, 0 = darker)
//   groundtruth.txt  timestamp px py pz qx qy qz qw     (motion capture; metres; Hamilton quaternion, w last)
//   images.txt       timestamp images/frame_00000000.png
//   imu.txt          timestamp ax ay az gx gy gz        (m/s^2, rad/s)
//   calib.txt        fx fy cx cy k1 k2 p1 p2 k3         (pixels; radial-tangential distortion)
// Units stay as in the files: seconds, metres, pixels. Quaternions are kept as written (not renormalised; the
// metrics normalise). events.txt holds tens of millions of lines: EventReader streams it through a fixed buffer.
// Every reader error names the file and line; timestamps must not decrease.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace vkp::data {
class LineReader;
class TextWriter;
}  // namespace vkp::data

namespace vkp::event_camera {

struct Event {
  double t_s = 0;
  uint16_t x = 0, y = 0;
  uint8_t polarity = 0;  // 1 brighter (ON), 0 darker (OFF); a file's -1 is read as 0
};

class EventReader {
 public:
  explicit EventReader(const std::string& path);
  ~EventReader();
  bool next(Event& event);  // false at the end of the file
  // Clears `batch` and fills it with up to `max_events` events; false when none were left.
  bool read(std::vector<Event>& batch, size_t max_events = 65536);
  size_t line_number() const;
  const std::string& path() const;

 private:
  std::unique_ptr<data::LineReader> in_;
  double last_t_s_ = -1e300;
};

// Calls `on_event` for every event in file order; returns how many there were.
size_t for_each_event(const std::string& path, const std::function<void(const Event&)>& on_event);

// Streams events.txt out in the dataset's form ("%.9f %d %d %d").
class EventWriter {
 public:
  explicit EventWriter(const std::string& path);
  ~EventWriter();
  void write(const Event& e);
  void close();

 private:
  std::unique_ptr<data::TextWriter> out_;
};
void write_events(const std::string& path, const std::vector<Event>& events);

struct StampedPose {
  double t_s = 0;
  Eigen::Vector3d p_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // Eigen stores (x, y, z, w); the file is qx qy qz qw
};
struct StampedImage {
  double t_s = 0;
  std::string path;  // relative to the sequence directory, as in the file
};
struct ImuSample {
  double t_s = 0;
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  // m/s^2
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   // rad/s
};
struct Calibration {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

std::vector<StampedPose> read_groundtruth(const std::string& path);
std::vector<StampedImage> read_images(const std::string& path);
std::vector<ImuSample> read_imu(const std::string& path);
Calibration read_calib(const std::string& path);
void write_groundtruth(const std::string& path, const std::vector<StampedPose>& poses);
void write_images(const std::string& path, const std::vector<StampedImage>& images);
void write_imu(const std::string& path, const std::vector<ImuSample>& samples);
void write_calib(const std::string& path, const Calibration& calib);

}  // namespace vkp::event_camera
