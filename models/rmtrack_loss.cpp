#include "models/rmtrack_loss.h"

#include <array>

#include "layers/ops/eltwise.h"
#include "layers/ops/loss.h"
#include "layers/ops/matmul.h"
#include "layers/ops/pool.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "render/mesh.h"
#include "runtime/error.h"

namespace vkp {

RmtrackLoss parse_rmtrack_loss(const std::string& name) {
  if (name == "label") return RmtrackLoss::Label;
  if (name == "point-matching") return RmtrackLoss::PointMatching;
  if (name == "both") return RmtrackLoss::Both;
  fail("rmtrack: unknown loss '{}' (label | point-matching | both)", name);
}

const char* rmtrack_loss_name(RmtrackLoss loss) {
  switch (loss) {
    case RmtrackLoss::Label: return "label";
    case RmtrackLoss::PointMatching: return "point-matching";
    case RmtrackLoss::Both: return "both";
  }
  return "?";
}

namespace {

// sum_k coefficients[k] u^k by Horner's rule; u >= 0 elementwise.
Tensor polynomial(Tensor u, const std::vector<double>& coefficients) {
  Tensor p = scale(u, float(coefficients.back()), float(coefficients[coefficients.size() - 2]));
  for (size_t k = coefficients.size() - 2; k-- > 0;) p = scale(mul(p, u), 1.0f, float(coefficients[k]));
  return p;
}

// Taylor coefficients in u = t^2 of sin t / t (first = 1) and (1 - cos t) / t^2 (first = 2), up to u^7.
std::vector<double> series(int first) {
  std::vector<double> c;
  double factorial = 1;
  for (int n = 2; n <= first; ++n) factorial *= n;
  for (int k = 0; k < 8; ++k) {
    c.push_back((k % 2 ? -1.0 : 1.0) / factorial);
    factorial *= double(first + 2 * k + 1) * double(first + 2 * k + 2);
  }
  return c;
}

}  // namespace

Tensor rotate_points_by_vector(Tensor r, Tensor q) {
  const Shape rs = r.shape(), qs = q.shape();
  if (rs.size() != 3 || rs[1] != 1 || rs[2] != 3 || qs.size() != 3 || qs[2] != 3 || qs[0] != rs[0])
    fail("rotate_points_by_vector: rotation vectors {} must be [B, 1, 3] and points {} [B, P, 3]", shape_str(rs),
         shape_str(qs));
  std::array<Tensor, 3> rc, qc;
  for (int a = 0; a < 3; ++a) rc[a] = slice(r, 2, a, a + 1), qc[a] = slice(q, 2, a, a + 1);
  const Tensor theta2 = add(add(mul(rc[0], rc[0]), mul(rc[1], rc[1])), mul(rc[2], rc[2]));  // [B, 1, 1]
  const Tensor a = polynomial(theta2, series(1)), b = polynomial(theta2, series(2));
  const Tensor r_dot_q = add(add(mul(rc[0], qc[0]), mul(rc[1], qc[1])), mul(rc[2], qc[2]));  // [B, P, 1]
  std::vector<Tensor> out;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3, k = (i + 2) % 3;
    const Tensor cross = sub(mul(rc[j], qc[k]), mul(rc[k], qc[j]));  // (r x q)_i
    const Tensor double_cross = sub(mul(rc[i], r_dot_q), mul(theta2, qc[i]));
    out.push_back(add(qc[i], add(mul(a, cross), mul(b, double_cross))));
  }
  return concat(out, 2);
}

Tensor point_matching_loss(Tensor prediction, const PointMatchingInputs& in, double translation_output_scale) {
  const Shape ps = prediction.shape();
  if (ps.size() != 2 || ps[1] != 6) fail("point_matching_loss: prediction {} must be [B, 6]", shape_str(ps));
  const int64_t B = ps[0];
  const Tensor r = reshape(slice(prediction, 1, 0, 3), {B, 1, 3});
  const Tensor dt = reshape(scale(slice(prediction, 1, 3, 6), float(1.0 / translation_output_scale)), {B, 1, 3});
  const Tensor translation = add(in.source_translation, mul(in.source_depth, dt));  // [B, 1, 3]
  const Tensor moved = add(rotate_points_by_vector(r, in.source_points), translation);
  return mse_loss(moved, in.target_points);
}

Tensor predicted_pose_mm(Tensor prediction, Tensor source, double translation_output_scale) {
  const Shape ps = prediction.shape();
  if (ps.size() != 2 || ps[1] != 6) fail("predicted_pose_mm: prediction {} must be [B, 6]", shape_str(ps));
  const int64_t B = ps[0];
  if (source.shape() != Shape{B, 3, 4})
    fail("predicted_pose_mm: source poses '{}' {} must be [{}, 3, 4]", source.name(), shape_str(source.shape()), B);
  const Tensor r = reshape(slice(prediction, 1, 0, 3), {B, 1, 3});
  // exp(r) R_src column by column: the columns of R_src as three points, rotated, are the rows of R^T.
  const Tensor columns = transpose(slice(source, 2, 0, 3), 1, 2);
  const Tensor R = transpose(rotate_points_by_vector(r, columns), 1, 2);
  const Tensor t_src = slice(source, 2, 3, 4);  // [B, 3, 1]
  const Tensor dt = reshape(scale(slice(prediction, 1, 3, 6), float(1.0 / translation_output_scale)), {B, 3, 1});
  const Tensor t = add(t_src, mul(expand(slice(t_src, 1, 2, 3), {B, 3, 1}), dt));
  return concat({R, t}, 2);
}

std::vector<Eigen::Vector3d> sample_model_points(const Mesh& mesh, int count) {
  const size_t n = mesh.vertex_count();
  if (n == 0) fail("rmtrack: mesh '{}' has no vertices for the point-matching loss", mesh.name);
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < count; ++k) {
    const size_t v = size_t(k) * n / size_t(count);
    points.emplace_back(mesh.positions[3 * v] * 1e-3, mesh.positions[3 * v + 1] * 1e-3, mesh.positions[3 * v + 2] * 1e-3);
  }
  return points;
}

double point_matching_error(const rmtrack::Pose& source, const rmtrack::Label& label, const rmtrack::Pose& target,
                            const std::vector<Eigen::Vector3d>& points_m, double diameter_m) {
  if (points_m.empty() || !(diameter_m > 0)) fail("point_matching_error: no points or diameter {}", diameter_m);
  const rmtrack::Pose moved = rmtrack::apply_pose_label(source, label);
  double sum = 0;
  for (const Eigen::Vector3d& p : points_m)
    sum += ((moved.R * p + moved.t_m) - (target.R * p + target.t_m)).squaredNorm();
  return sum / (3.0 * double(points_m.size()) * diameter_m * diameter_m);
}

FlowTarget flow_target(const FlowInputs& in, Tensor xyz_mm, Tensor mask) {
  Graph& g = xyz_mm.graph();
  const int64_t B = xyz_mm.dim(0), S = xyz_mm.dim(2), P = S * S;
  if (xyz_mm.rank() != 4 || xyz_mm.dim(1) != 3 || xyz_mm.dim(3) != S || S % 8 != 0)
    fail("rmtrack flow: xyz '{}' has shape {}, expected [B, 3, S, S] with S a multiple of 8", xyz_mm.name(),
         shape_str(xyz_mm.shape()));
  std::vector<float> grid(size_t(2 * P));
  for (int64_t p = 0; p < P; ++p) grid[size_t(p)] = float(p % S), grid[size_t(P + p)] = float(p / S);
  const Tensor pixels = g.constant("rmtrack.flow_pixel_grid", {1, 2, P}, std::move(grid));
  const Tensor camera = add(matmul(in.rotation, reshape(xyz_mm, {B, 3, P})), in.translation);  // [B, 3, P]
  const Tensor projected = add(mul(in.focal, div(slice(camera, 1, 0, 2), slice(camera, 1, 2, 3))), in.centre);
  const Tensor m = reshape(mask, {B, 1, P});
  const Tensor masked_flow = reshape(mul(sub(projected, pixels), m), {B, 2, S, S});
  const Tensor weight = avg_pool2d(mask, 8, 8);  // the share of object pixels per patch
  const Tensor mean_flow = div(avg_pool2d(masked_flow, 8, 8), scale(weight, 1.0f, 1e-6f));
  return {scale(mean_flow, float(1.0 / kFlowScale)), weight};
}

Tensor flow_loss(Tensor predicted, const FlowTarget& t) {
  if (predicted.shape() != t.flow.shape())
    fail("rmtrack flow: prediction '{}' {} does not match the target {}", predicted.name(),
         shape_str(predicted.shape()), shape_str(t.flow.shape()));
  const Tensor error = sub(predicted, t.flow);
  return div(sum(mul(t.weight, mul(error, error))), scale(sum(t.weight), 1.0f, 1e-6f));
}

}  // namespace vkp
