// Point-to-plane ICP (icp.h): nanoflann k-d tree over the target, Gauss-Newton on the linearized point-to-plane
// error with Huber weights, small-motion updates composed on the left.
#include "label/icp.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <memory>
#include <nanoflann.hpp>

namespace vkp::label {

namespace {

struct CloudAdaptor {
  const std::vector<Eigen::Vector3d>& points;
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return points[i][long(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CloudAdaptor>, CloudAdaptor, 3>;

constexpr double kMinNormalCosine = 0.866;  // 30 degrees
constexpr double kFeatureHuberM = 0.005;

Eigen::Isometry3d exp_se3_small(const Eigen::Matrix<double, 6, 1>& x) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d w = x.head<3>();
  if (w.norm() > 0) T.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  T.translation() = x.tail<3>();
  return T;
}

}  // namespace

PointCloud cloud_from_depth(const data::ImageF32& depth_m, const Intrinsics& k, int step_px, double max_edge_fraction) {
  PointCloud cloud;
  const int s = step_px;
  auto point = [&](int x, int y) { return k.back_project(x, y, depth_m.at(x, y)); };
  // A depth edge shows as a second difference far from zero; a tilted plane or a gentle curve does not.
  auto smooth = [&](float before, float centre, float after) {
    return before > 0 && after > 0 && std::abs(before + after - 2 * centre) < max_edge_fraction * centre;
  };
  for (int y = s; y + s < depth_m.height; y += s)
    for (int x = s; x + s < depth_m.width; x += s) {
      const float d = depth_m.at(x, y);
      if (!(d > 0)) continue;
      if (!smooth(depth_m.at(x - s, y), d, depth_m.at(x + s, y)) ||
          !smooth(depth_m.at(x, y - s), d, depth_m.at(x, y + s)))
        continue;
      // Central differences: less sensitive to the depth noise than one-sided ones.
      Eigen::Vector3d n = (point(x + s, y) - point(x - s, y)).cross(point(x, y + s) - point(x, y - s));
      if (n.norm() < 1e-12) continue;
      n.normalize();
      const Eigen::Vector3d p = point(x, y);
      if (n.dot(p) > 0) n = -n;
      cloud.points_m.push_back(p);
      cloud.normals.push_back(n);
    }
  return cloud;
}

IcpResult icp_point_to_plane(const PointCloud& source, const PointCloud& target, const Eigen::Isometry3d& initial,
                             const IcpLevel& level, const IcpOptions& options, const FeatureAnchors& anchors) {
  IcpResult result;
  result.target_from_source = initial;
  if (int(source.points_m.size()) < options.min_correspondences ||
      int(target.points_m.size()) < options.min_correspondences)
    return result;
  const CloudAdaptor adaptor{target.points_m};
  const KdTree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16));  // built by the constructor
  const double max2 = level.max_distance_m * level.max_distance_m;
  Eigen::Isometry3d T = initial;
  for (int it = 0; it <= level.iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    double sum2 = 0;
    int count = 0;
    for (size_t i = 0; i < source.points_m.size(); ++i) {
      const Eigen::Vector3d q = T * source.points_m[i];
      size_t index = 0;
      double dist2 = 0;
      nanoflann::KNNResultSet<double> found(1);
      found.init(&index, &dist2);
      tree.findNeighbors(found, q.data(), nanoflann::SearchParams());
      if (dist2 > max2) continue;
      const Eigen::Vector3d& n = target.normals[index];
      // Surfaces facing other ways are not the same surface (an edge, the other side of a thin object).
      if (n.dot(T.linear() * source.normals[i]) < kMinNormalCosine) continue;
      const double r = n.dot(q - target.points_m[index]);
      const double w = std::abs(r) <= options.huber_m ? 1.0 : options.huber_m / std::abs(r);
      Eigen::Matrix<double, 6, 1> J;
      J << q.cross(n), n;
      H += w * J * J.transpose();
      g += w * J * r;
      sum2 += r * r;
      ++count;
    }
    for (size_t f = 0; f < anchors.source_m.size(); ++f) {
      const Eigen::Vector3d q = T * anchors.source_m[f];
      const Eigen::Vector3d r = q - anchors.target_m[f];
      const double w = options.feature_weight * (r.norm() <= kFeatureHuberM ? 1.0 : kFeatureHuberM / r.norm());
      Eigen::Matrix<double, 3, 6> J;
      J << -skew(q), Eigen::Matrix3d::Identity();
      H += w * J.transpose() * J;
      g += w * J.transpose() * r;
    }
    result.correspondences = count;
    result.rms_m = count ? std::sqrt(sum2 / count) : 0;
    result.overlap = double(count) / double(source.points_m.size());
    result.information = H / std::max(result.rms_m * result.rms_m, 1e-12);
    // The last pass only measures the final transform.
    if (count < options.min_correspondences || it == level.iterations) break;
    const Eigen::Matrix<double, 6, 1> dx = H.ldlt().solve(-g);
    T = exp_se3_small(dx) * T;
    if (dx.head<3>().norm() < 1e-6 && dx.tail<3>().norm() < 1e-6) {
      // Converged: measure once more with the same transform.
      it = level.iterations - 1;
    }
  }
  result.ok = result.correspondences >= options.min_correspondences;
  result.target_from_source = T;
  return result;
}

IcpResult icp_point_to_plane(const data::ImageF32& source_depth_m, const data::ImageF32& target_depth_m,
                             const Intrinsics& k, const Eigen::Isometry3d& initial, const IcpOptions& options,
                             const FeatureAnchors& anchors) {
  IcpResult result;
  result.target_from_source = initial;
  for (const IcpLevel& level : options.levels) {
    const int step_px = std::max(1, int(std::lround(level.step_px * source_depth_m.width / 640.0)));
    const PointCloud source = cloud_from_depth(source_depth_m, k, step_px);
    const PointCloud target = cloud_from_depth(target_depth_m, k, step_px);
    result = icp_point_to_plane(source, target, result.target_from_source, level, options, anchors);
    if (!result.ok) return result;
  }
  return result;
}

}  // namespace vkp::label
