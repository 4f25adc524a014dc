# vkpose_runtime: the Vulkan device, memory, tensors, the step graph and its autograd, the memory planner, the
# recorder, and the kernel registry with every compute shader under shaders/ embedded as SPIR-V.
vkpose_embed_shaders(vkpose_shaders ${CMAKE_SOURCE_DIR}/shaders)

add_library(vkpose_runtime STATIC
  atomic_file.cpp
  autograd.cpp
  device.cpp
  graph.cpp
  kernels.cpp
  memory.cpp
  parameters.cpp
  planner.cpp
  recorder.cpp
  step.cpp
  tensor.cpp)
vkpose_include_root(vkpose_runtime runtime)
target_link_libraries(vkpose_runtime PUBLIC Vulkan::Vulkan fmt::fmt PRIVATE vkpose_shaders)
