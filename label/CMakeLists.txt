# vkpose_label: the automatic labeler (features, matching, ICP, pose graph, bundle adjustment). Ceres and OpenCV's
# feature modules reach only these files.
add_library(vkpose_label STATIC
  bundle_adjustment.cpp
  features.cpp
  icp.cpp
  label_eval.cpp
  label_output.cpp
  labeler.cpp
  matching.cpp
  pose_graph.cpp
  synth_rgbd_sequence.cpp)
vkpose_include_root(vkpose_label runtime layers render data label)
target_link_libraries(vkpose_label PUBLIC vkpose_data PRIVATE Ceres::ceres ${OpenCV_LIBS})
