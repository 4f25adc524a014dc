// The graph-level 6-D rotation, geodesic angle and translation distance against float64 CPU references through the
// op harness (forward and central finite differences), plus orthonormality of the 6-D head's output and agreement
// with the CPU rotation_from_6d the trainers decode with.
#include "layers/pose_geometry.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "op_harness.h"
#include "runtime/error.h"
#include "test_support.h"
#include "trainers/bop_pose/common.h"

namespace vkp::test {
namespace {

// Gram-Schmidt of one 6-vector in float64, R row-major (row, column).
void rotation_6d_ref(const double* a, double* R) {
  Eigen::Vector3d a1(a[0], a[1], a[2]), a2(a[3], a[4], a[5]);
  Eigen::Vector3d x = a1 / std::sqrt(a1.squaredNorm() + 1e-12);
  Eigen::Vector3d z = x.cross(a2);
  z /= std::sqrt(z.squaredNorm() + 1e-12);
  Eigen::Vector3d y = z.cross(x);
  for (int r = 0; r < 3; ++r) R[3 * r] = x[r], R[3 * r + 1] = y[r], R[3 * r + 2] = z[r];
}

VKPOSE_OP_CASES(pose_geometry) {
  OpCase six;
  six.name = "rotation_matrix_from_6d/5x3";
  six.input_shapes = {{5, 3, 6}};
  six.build = [](Graph&, const std::vector<Tensor>& in) { return rotation_matrix_from_6d(in[0]); };
  six.reference = [](const std::vector<Values>& in) {
    Values R(in[0].size() / 6 * 9);
    for (size_t i = 0; i < in[0].size() / 6; ++i) rotation_6d_ref(&in[0][6 * i], &R[9 * i]);
    return R;
  };
  six.adjust_input = [](int, std::vector<float>& v) {  // keep |a1| and |a1 x a2| away from 0
    for (size_t i = 0; i < v.size(); i += 6) v[i] += v[i] >= 0 ? 0.5f : -0.5f, v[i + 4] += v[i + 4] >= 0 ? 0.5f : -0.5f;
  };

  OpCase geo;
  geo.name = "geodesic_angle/7";
  geo.input_shapes = {{7, 6}, {7, 6}};
  // The inputs are 6-D vectors turned into rotations in the graph, so both sides stay rotations under perturbation.
  geo.build = [](Graph&, const std::vector<Tensor>& in) {
    return geodesic_angle(rotation_matrix_from_6d(in[0]), rotation_matrix_from_6d(in[1]));
  };
  geo.reference = [](const std::vector<Values>& in) {
    Values out(7);
    for (size_t i = 0; i < 7; ++i) {
      double A[9], B[9], trace = 0;
      rotation_6d_ref(&in[0][6 * i], A);
      rotation_6d_ref(&in[1][6 * i], B);
      for (int k = 0; k < 9; ++k) trace += A[k] * B[k];
      out[i] = std::acos(std::clamp((trace - 1) / 2, -1 + 1e-6, 1 - 1e-6));
    }
    return out;
  };
  geo.adjust_input = six.adjust_input;

  OpCase dist;
  dist.name = "euclidean_distance/4x5x3";
  dist.input_shapes = {{4, 5, 3}, {4, 5, 3}};
  dist.build = [](Graph&, const std::vector<Tensor>& in) { return euclidean_distance(in[0], in[1]); };
  dist.reference = [](const std::vector<Values>& in) {
    Values out(in[0].size() / 3);
    for (size_t i = 0; i < out.size(); ++i) {
      double s = 0;
      for (size_t k = 0; k < 3; ++k) s += (in[0][3 * i + k] - in[1][3 * i + k]) * (in[0][3 * i + k] - in[1][3 * i + k]);
      out[i] = std::sqrt(s + 1e-12);
    }
    return out;
  };
  dist.adjust_input = [](int input, std::vector<float>& v) {  // keep |a - b| away from 0
    if (input == 0) for (size_t i = 0; i < v.size(); i += 3) v[i] += 2.5f;
  };
  return {six, geo, dist};
}

TEST(PoseGeometry, SixDHeadIsOrthonormalAndMatchesTheCpuDecoder) {
  Graph g(device(), Graph::Mode::Eager);
  std::vector<float> r6 = random_floats(11 * 6, 21, -2.0, 2.0);
  Tensor R = rotation_matrix_from_6d(g.constant("r6", {11, 6}, r6));
  ASSERT_EQ(R.shape(), (Shape{11, 3, 3}));
  std::vector<float> got = g.read(R);
  for (size_t i = 0; i < 11; ++i) {
    Eigen::Matrix3d M;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) M(r, c) = got[9 * i + size_t(3 * r + c)];
    EXPECT_LE((M.transpose() * M - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-5) << "rotation " << i;
    EXPECT_NEAR(M.determinant(), 1.0, 1e-5) << "rotation " << i;
    EXPECT_LE((M - rotation_from_6d(&r6[6 * i])).cwiseAbs().maxCoeff(), 1e-5) << "rotation " << i;
  }
  expect_error([&] { rotation_matrix_from_6d(g.constant("bad", {2, 5}, std::vector<float>(10))); },
               {"rotation_matrix_from_6d", "[..., 6]"});
}

}  // namespace
}  // namespace vkp::test
