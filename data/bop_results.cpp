// The BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (t in mm in the file, metres in PoseEstimate). The
// header line is optional, as for the toolkit.
#include <cmath>

#include "data/bop.h"
#include "data/rotation_check.h"
#include "data/text_io.h"
#include "runtime/error.h"

namespace vkp::bop {

namespace {
constexpr std::string_view kHeader = "scene_id,im_id,obj_id,score,R,t,time";
}

void write_results_csv(const std::string& path, const std::vector<PoseEstimate>& estimates) {
  data::TextWriter out(path);
  out.text(kHeader).ch('\n');
  for (const PoseEstimate& e : estimates) {
    out.integer(e.scene_id).ch(',').integer(e.im_id).ch(',').integer(e.obj_id).ch(',').real(e.score).ch(',');
    for (int i = 0; i < 9; ++i) {
      if (i) out.ch(' ');
      out.real(e.R(i / 3, i % 3));
    }
    out.ch(',');
    for (int i = 0; i < 3; ++i) {
      if (i) out.ch(' ');
      out.real(e.t_m[i] * 1e3);
    }
    out.ch(',').real(e.time_s).ch('\n');
  }
  out.close();
}

std::vector<PoseEstimate> read_results_csv(const std::string& path) {
  data::LineReader in(path);
  static const data::Columns columns("scene_id im_id obj_id score R t time");
  std::string_view line;
  std::vector<PoseEstimate> estimates;
  data::RotationChecker rotations(path);
  while (in.next(line)) {
    // As the toolkit's inout.load_bop_results: line 1 is the header only if it contains it, otherwise data.
    if (in.line_number() == 1 && line.find(kHeader) != std::string_view::npos) continue;
    if (line.empty()) continue;
    const data::Fields f(in, line, columns, ',');
    PoseEstimate e;
    e.scene_id = f.natural(0);
    e.im_id = f.natural(1);
    e.obj_id = f.natural(2);
    e.score = f.real(3);
    const std::vector<double> R = data::parse_reals(f, 4, 9), t = data::parse_reals(f, 5, 3);
    for (int i = 0; i < 9; ++i) e.R(i / 3, i % 3) = R[size_t(i)];
    e.R = rotations.check(e.R, fmt::format("line {}, column R", in.line_number()));
    e.t_m = Eigen::Vector3d(t[0], t[1], t[2]) * 1e-3;
    e.time_s = f.real(6);
    estimates.push_back(e);
  }
  return estimates;
}

}  // namespace vkp::bop
