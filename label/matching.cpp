// Matching and RANSAC rigid fit (matching.h).
#include "label/matching.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <map>
#include <opencv2/features2d.hpp>

#include "runtime/random.h"

namespace vkp::label {

namespace {

// Rows of `f`'s SIFT descriptors, with the feature index of each row.
cv::Mat sift_rows(const FrameFeatures& f, std::vector<int>& index) {
  for (size_t i = 0; i < f.features.size(); ++i)
    if (f.features[i].marker_corner < 0) index.push_back(int(i));
  cv::Mat rows(int(index.size()), FrameFeatures::kDescriptorSize, CV_32F);
  for (size_t r = 0; r < index.size(); ++r)
    std::copy_n(f.descriptors.data() + size_t(index[r]) * FrameFeatures::kDescriptorSize,
                FrameFeatures::kDescriptorSize, rows.ptr<float>(int(r)));
  return rows;
}

// Best match of each query row that passes the ratio test, -1 otherwise.
std::vector<int> ratio_matches(const cv::Mat& query, const cv::Mat& train, double ratio) {
  std::vector<int> best(size_t(query.rows), -1);
  if (query.rows == 0 || train.rows < 2) return best;
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(query, train, knn, 2);
  for (const auto& m : knn)
    if (m.size() == 2 && m[0].distance < ratio * m[1].distance) best[size_t(m[0].queryIdx)] = m[0].trainIdx;
  return best;
}

}  // namespace

std::vector<Match> match_features(const FrameFeatures& a, const FrameFeatures& b, double ratio) {
  std::vector<Match> matches;
  std::map<int, int> corner_in_b;
  for (size_t j = 0; j < b.features.size(); ++j)
    if (b.features[j].marker_corner >= 0) corner_in_b[b.features[j].marker_corner] = int(j);
  for (size_t i = 0; i < a.features.size(); ++i)
    if (const int c = a.features[i].marker_corner; c >= 0)
      if (auto it = corner_in_b.find(c); it != corner_in_b.end()) matches.push_back({int(i), it->second});

  std::vector<int> index_a, index_b;
  const cv::Mat rows_a = sift_rows(a, index_a), rows_b = sift_rows(b, index_b);
  const std::vector<int> a_to_b = ratio_matches(rows_a, rows_b, ratio);
  const std::vector<int> b_to_a = ratio_matches(rows_b, rows_a, ratio);
  // Mutual: a repeated texture (the markers' cells) would otherwise pair several keypoints with one.
  for (size_t r = 0; r < a_to_b.size(); ++r)
    if (const int s = a_to_b[r]; s >= 0 && b_to_a[size_t(s)] == int(r))
      matches.push_back({index_a[r], index_b[size_t(s)]});
  return matches;
}

Eigen::Isometry3d fit_rigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  Eigen::Matrix3Xd s(3, long(src.size())), d(3, long(dst.size()));
  for (size_t i = 0; i < src.size(); ++i) s.col(long(i)) = src[i], d.col(long(i)) = dst[i];
  Eigen::Isometry3d T;
  T.matrix() = Eigen::umeyama(s, d, false);
  return T;
}

RigidFit ransac_rigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                      const RansacOptions& options) {
  RigidFit best;
  const size_t n = src.size();
  if (n < 3 || n != dst.size()) return best;
  const double limit2 = options.inlier_distance_m * options.inlier_distance_m;
  auto inliers_of = [&](const Eigen::Isometry3d& T) {
    std::vector<int> in;
    for (size_t i = 0; i < n; ++i)
      if ((T * src[i] - dst[i]).squaredNorm() < limit2) in.push_back(int(i));
    return in;
  };
  Rng rng(options.seed, "ransac_rigid");
  std::vector<int> best_inliers;
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  for (int it = 0; it < options.iterations; ++it) {
    const size_t i0 = size_t(rng.below(n)), i1 = size_t(rng.below(n)), i2 = size_t(rng.below(n));
    if (i0 == i1 || i1 == i2 || i0 == i2) continue;
    // Degenerate (nearly collinear) samples fix no rotation about their line.
    const Eigen::Vector3d e1 = src[i1] - src[i0], e2 = src[i2] - src[i0];
    if (e1.cross(e2).norm() < 1e-5) continue;
    const Eigen::Isometry3d T = fit_rigid({src[i0], src[i1], src[i2]}, {dst[i0], dst[i1], dst[i2]});
    std::vector<int> in = inliers_of(T);
    if (in.size() > best_inliers.size()) best_inliers = std::move(in), best_T = T;
  }
  for (int refit = 0; refit < 2 && best_inliers.size() >= 3; ++refit) {
    std::vector<Eigen::Vector3d> s, d;
    for (int i : best_inliers) s.push_back(src[size_t(i)]), d.push_back(dst[size_t(i)]);
    best_T = fit_rigid(s, d);
    best_inliers = inliers_of(best_T);
  }
  best.dst_from_src = best_T;
  best.inliers = best_inliers;
  double sum2 = 0;
  for (int i : best_inliers) sum2 += (best_T * src[size_t(i)] - dst[size_t(i)]).squaredNorm();
  best.rms_m = best_inliers.empty() ? 0 : std::sqrt(sum2 / double(best_inliers.size()));
  best.ok = int(best_inliers.size()) >= options.min_inliers;
  return best;
}

FrameMatch match_frames(const FrameFeatures& a, const FrameFeatures& b, const RansacOptions& options, double ratio) {
  FrameMatch out;
  const std::vector<Match> matches = match_features(a, b, ratio);
  out.candidates = int(matches.size());
  std::vector<Eigen::Vector3d> src, dst;
  for (const Match& m : matches)
    src.push_back(b.features[size_t(m.b)].point_m), dst.push_back(a.features[size_t(m.a)].point_m);
  out.fit = ransac_rigid(src, dst, options);
  for (int i : out.fit.inliers) out.inliers.push_back(matches[size_t(i)]);
  return out;
}

}  // namespace vkp::label
