# vkpose_data: dataset readers and writers (BOP, Event Camera Dataset, Cambridge Landmarks), synthetic datasets,
# and the metrics of the papers.
add_library(vkpose_data STATIC
  bop.cpp
  bop_images.cpp
  bop_results.cpp
  cambridge.cpp
  event_camera.cpp
  event_image.cpp
  json_doc.cpp
  metrics.cpp
  metrics_report.cpp
  plots.cpp
  ply.cpp
  rotation_check.cpp
  pose_eval.cpp
  synth_bop.cpp
  synth_events.cpp
  synth_landmarks.cpp
  synth_objects.cpp
  synth_textures.cpp
  text_io.cpp)
vkpose_include_root(vkpose_data runtime layers render data)
target_link_libraries(vkpose_data PUBLIC vkpose_render Eigen3::Eigen nlohmann_json::nlohmann_json
                                  PRIVATE ${OpenCV_LIBS})
