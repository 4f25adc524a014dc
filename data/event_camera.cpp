#include "data/event_camera.h"

#include "data/text_io.h"
#include "runtime/error.h"

namespace vkp::event_camera {

using data::Columns;
using data::Fields;
using data::LineReader;
using data::TextWriter;

namespace {

constexpr int kTimestampDecimals = 9;  // the dataset writes nanosecond-resolution seconds

// Reads every non-empty line of a timestamped file; `parse` turns the fields into a record.
template <typename T, typename Parse>
std::vector<T> read_records(const std::string& path, const Columns& columns, Parse parse) {
  LineReader in(path);
  std::vector<T> records;
  std::string_view line;
  double last_t = -1e300;
  while (in.next(line)) {
    if (line.empty() || line[0] == '#') continue;
    const Fields f(in, line, columns);
    const double t = f.real(0);
    if (t < last_t) f.fail(0, fmt::format("timestamp goes backwards (previous {})", last_t));
    last_t = t;
    records.push_back(parse(f, t));
  }
  return records;
}

Eigen::Quaterniond quaternion_xyzw(const Fields& f, size_t first) {
  const Eigen::Quaterniond q(f.real(first + 3), f.real(first), f.real(first + 1), f.real(first + 2));
  if (q.norm() < 1e-6) f.fail(first, "quaternion has zero length");
  return q;
}

TextWriter& timestamp(TextWriter& out, double t_s) { return out.fixed(t_s, kTimestampDecimals); }

}  // namespace

EventReader::EventReader(const std::string& path) : in_(std::make_unique<LineReader>(path)) {}
EventReader::~EventReader() = default;
size_t EventReader::line_number() const { return in_->line_number(); }
const std::string& EventReader::path() const { return in_->path(); }

bool EventReader::next(Event& e) {
  static const Columns columns("timestamp x y polarity");
  std::string_view line;
  do {
    if (!in_->next(line)) return false;
  } while (line.empty() || line[0] == '#');
  const Fields f(*in_, line, columns);
  e.t_s = f.real(0);
  if (e.t_s < last_t_s_) f.fail(0, fmt::format("timestamp goes backwards (previous {})", last_t_s_));
  last_t_s_ = e.t_s;
  const int64_t x = f.integer(1), y = f.integer(2), p = f.integer(3);
  if (x < 0 || x > 65535) f.fail(1, "pixel x out of range");
  if (y < 0 || y > 65535) f.fail(2, "pixel y out of range");
  if (p != 0 && p != 1 && p != -1) f.fail(3, "polarity must be 0 or 1 (or -1)");
  e.x = uint16_t(x);
  e.y = uint16_t(y);
  e.polarity = p == 1 ? 1 : 0;
  return true;
}

bool EventReader::read(std::vector<Event>& batch, size_t max_events) {
  batch.clear();
  Event e;
  while (batch.size() < max_events && next(e)) batch.push_back(e);
  return !batch.empty();
}

size_t for_each_event(const std::string& path, const std::function<void(const Event&)>& on_event) {
  EventReader reader(path);
  Event e;
  size_t n = 0;
  while (reader.next(e)) {
    on_event(e);
    ++n;
  }
  return n;
}

EventWriter::EventWriter(const std::string& path) : out_(std::make_unique<TextWriter>(path)) {}
EventWriter::~EventWriter() = default;

void EventWriter::write(const Event& e) {
  timestamp(*out_, e.t_s).ch(' ').integer(e.x).ch(' ').integer(e.y).ch(' ').integer(e.polarity).ch('\n');
}

void EventWriter::close() { out_->close(); }

void write_events(const std::string& path, const std::vector<Event>& events) {
  EventWriter out(path);
  for (const Event& e : events) out.write(e);
  out.close();
}

std::vector<StampedPose> read_groundtruth(const std::string& path) {
  static const Columns columns("timestamp px py pz qx qy qz qw");
  return read_records<StampedPose>(path, columns, [](const Fields& f, double t) {
    return StampedPose{t, Eigen::Vector3d(f.real(1), f.real(2), f.real(3)), quaternion_xyzw(f, 4)};
  });
}

std::vector<StampedImage> read_images(const std::string& path) {
  static const Columns columns("timestamp image");
  return read_records<StampedImage>(path, columns, [](const Fields& f, double t) {
    return StampedImage{t, std::string(f.text(1))};
  });
}

std::vector<ImuSample> read_imu(const std::string& path) {
  static const Columns columns("timestamp ax ay az gx gy gz");
  return read_records<ImuSample>(path, columns, [](const Fields& f, double t) {
    return ImuSample{t, Eigen::Vector3d(f.real(1), f.real(2), f.real(3)),
                     Eigen::Vector3d(f.real(4), f.real(5), f.real(6))};
  });
}

Calibration read_calib(const std::string& path) {
  static const Columns columns("fx fy cx cy k1 k2 p1 p2 k3");
  LineReader in(path);
  std::string_view line;
  do {
    if (!in.next(line)) vkp::fail("{}: no calibration line (expected {})", path, columns.joined);
  } while (line.empty() || line[0] == '#');
  const Fields f(in, line, columns);
  Calibration c{f.real(0), f.real(1), f.real(2), f.real(3), f.real(4), f.real(5), f.real(6), f.real(7), f.real(8)};
  if (c.fx <= 0) f.fail(0, "focal length must be positive");
  if (c.fy <= 0) f.fail(1, "focal length must be positive");
  return c;
}

void write_groundtruth(const std::string& path, const std::vector<StampedPose>& poses) {
  TextWriter out(path);
  for (const StampedPose& p : poses) {
    timestamp(out, p.t_s);
    for (double v : {p.p_m.x(), p.p_m.y(), p.p_m.z(), p.q.x(), p.q.y(), p.q.z(), p.q.w()}) out.ch(' ').real(v);
    out.ch('\n');
  }
  out.close();
}

void write_images(const std::string& path, const std::vector<StampedImage>& images) {
  TextWriter out(path);
  for (const StampedImage& i : images) {
    if (i.path.empty() || i.path.find_first_of(" \t\n") != std::string::npos)
      vkp::fail("{}: image path \"{}\" must be non-empty without spaces", path, i.path);
    timestamp(out, i.t_s).ch(' ').text(i.path).ch('\n');
  }
  out.close();
}

void write_imu(const std::string& path, const std::vector<ImuSample>& samples) {
  TextWriter out(path);
  for (const ImuSample& s : samples) {
    timestamp(out, s.t_s);
    for (int i = 0; i < 3; ++i) out.ch(' ').real(s.accel[i]);
    for (int i = 0; i < 3; ++i) out.ch(' ').real(s.gyro[i]);
    out.ch('\n');
  }
  out.close();
}

void write_calib(const std::string& path, const Calibration& c) {
  TextWriter out(path);
  out.real(c.fx);
  for (double v : {c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2, c.k3}) out.ch(' ').real(v);
  out.ch('\n');
  out.close();
}

}  // namespace vkp::event_camera
