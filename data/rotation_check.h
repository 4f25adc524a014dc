#pragma once
// Rotations read from files (BOP's cam_R_m2c and cam_R_w2c, the R of a results CSV): a matrix that is a rotation
// to the precision files are written in is taken as it is; one slightly off (rounded digits, a tool that writes
// floats) is replaced by the nearest rotation and the repair is reported once per file; anything else (zero,
// scaled, a reflection) is an error naming where it was read.
#include <Eigen/Core>
#include <string>

namespace vkp::data {

class RotationChecker {
 public:
  static constexpr double kExact = 1e-3;   // max |R^T R - I| taken as it is (4 decimals give ~2e-4)
  static constexpr double kRepair = 2e-2;  // up to this, re-orthonormalized (nearest rotation by SVD)

  explicit RotationChecker(std::string file) : file_(std::move(file)) {}
  ~RotationChecker();  // reports the repairs, if any, on stderr

  // `where`: e.g. "/12/0/cam_R_m2c" or "line 7", for the error.
  Eigen::Matrix3d check(const Eigen::Matrix3d& R, const std::string& where);
  size_t repaired() const { return repaired_; }

 private:
  std::string file_;
  size_t repaired_ = 0;
  double worst_ = 0;
};

}  // namespace vkp::data
