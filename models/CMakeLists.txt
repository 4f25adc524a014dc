# vkpose_models: the networks of the five papers and their backbones (ResNet50, VGG19, ViT).
add_library(vkpose_models STATIC
  camera_pose_cnn.cpp
  event_pose_transformer.cpp
  lsa.cpp
  poselectr.cpp
  resnet50.cpp
  rmtrack.cpp
  rmtrack_flow_pose.cpp
  rmtrack_geometry.cpp
  rmtrack_loss.cpp
  stpose.cpp
  vgg19.cpp
  vit.cpp)
vkpose_include_root(vkpose_models runtime layers render data models)
target_link_libraries(vkpose_models PUBLIC vkpose_data PRIVATE ${OpenCV_LIBS})
