#pragma once
// Cambridge Landmarks (Kendall et al., PoseNet), dataset_train.txt / dataset_test.txt per scene:
//   Visual Landmark Dataset V1
//   ImageFile, Camera Position [X Y Z W P Q R]
//   <blank line>
//   seq13/frame00158.png 25.317314 -0.228082 54.493720 0.374564 0.002123 0.915022 -0.149782
// X Y Z is the camera centre in metres (scene frame); W P Q R the camera orientation quaternion, w FIRST, kept as
// written (not renormalised; the metrics normalise). Image paths are relative to the scene directory.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace vkp::cambridge {

struct Frame {
  std::string image;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

// Skips the three header lines (the first must be there; the file may end after them).
std::vector<Frame> read_frames(const std::string& path);
void write_frames(const std::string& path, const std::vector<Frame>& frames);

}  // namespace vkp::cambridge
