# vkpose_runtime: the Vulkan device, memory, tensors, the step graph and its autograd, the memory planner, the
# recorder, and the kernel registry with every compute shader under shaders/ embedded as SPIR-V.
vkpose_embed_shaders(vkpose_shaders ${CMAKE_SOURCE_DIR}/shaders)

add_library(vkpose_runtime STATIC
  atomic_file.cpp
  autograd.cpp
  device.cpp
  distributed.cpp
  gradient_sync.cpp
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
# Data-parallel training over MPI (runtime/distributed.h); without it every process is a world of one.
if(VKPOSE_WITH_MPI)
  target_compile_definitions(vkpose_runtime PRIVATE VKPOSE_WITH_MPI)
  target_link_libraries(vkpose_runtime PRIVATE MPI::MPI_C)
endif()
