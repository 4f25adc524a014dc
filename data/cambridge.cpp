#include "data/cambridge.h"

#include "data/text_io.h"
#include "runtime/error.h"

namespace vkp::cambridge {

namespace {
constexpr int kHeaderLines = 3;
}

std::vector<Frame> read_frames(const std::string& path) {
  static const data::Columns columns("image X Y Z W P Q R");
  data::LineReader in(path);
  std::string_view line;
  for (int i = 0; i < kHeaderLines; ++i)
    if (!in.next(line)) {
      if (i == 0) vkp::fail("{}: empty file, expected {} header lines", path, kHeaderLines);
      return {};
    }
  std::vector<Frame> frames;
  while (in.next(line)) {
    if (line.find_first_not_of(" \t") == std::string_view::npos) continue;
    const data::Fields f(in, line, columns);
    Frame frame;
    frame.image = std::string(f.text(0));
    frame.position_m = Eigen::Vector3d(f.real(1), f.real(2), f.real(3));
    frame.q = Eigen::Quaterniond(f.real(4), f.real(5), f.real(6), f.real(7));  // (w, x, y, z)
    if (frame.q.norm() < 1e-6) f.fail(4, "quaternion has zero length");
    frames.push_back(std::move(frame));
  }
  return frames;
}

void write_frames(const std::string& path, const std::vector<Frame>& frames) {
  data::TextWriter out(path);
  out.text("Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n");
  for (const Frame& f : frames) {
    if (f.image.empty() || f.image.find_first_of(" \t\n") != std::string::npos)
      vkp::fail("{}: image path \"{}\" must be non-empty without spaces", path, f.image);
    out.text(f.image);
    for (double v : {f.position_m.x(), f.position_m.y(), f.position_m.z(), f.q.w(), f.q.x(), f.q.y(), f.q.z()})
      out.ch(' ').real(v);
    out.ch('\n');
  }
  out.close();
}

}  // namespace vkp::cambridge
