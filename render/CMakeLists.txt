# vkpose_render: meshes (assimp) and the compute renderer, with Vulkan's graphics pipeline as its reference.
vkpose_graphics_shaders(vkpose_graphics_shaders ${CMAKE_SOURCE_DIR}/shaders/render/graphics)

add_library(vkpose_render STATIC
  graphics_raster.cpp
  image_io.cpp
  mesh.cpp
  ply_check.cpp
  render_compare.cpp
  renderer.cpp
  renderer_api.cpp)
vkpose_include_root(vkpose_render runtime layers render)
add_dependencies(vkpose_render vkpose_graphics_shaders)
target_include_directories(vkpose_render PRIVATE ${vkpose_graphics_shaders_DIR})
target_link_libraries(vkpose_render PUBLIC vkpose_layers PRIVATE assimp::assimp ${OpenCV_LIBS})
