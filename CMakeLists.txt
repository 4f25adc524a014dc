cmake_minimum_required(VERSION 3.25)
project(vkpose LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
# Vulkan structs are initialized with only their sType: the rest zero-initializes by design.
add_compile_options(-Wall -Wextra -Wno-missing-field-initializers)

option(VKPOSE_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
# The file readers' fuzz targets (tests/fuzz: clang, libFuzzer, ASan and UBSan), run by the test fuzz.readers.
option(VKPOSE_FUZZ "Build and run the reader fuzz targets as the test fuzz.readers" ON)
if(VKPOSE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Vulkan REQUIRED)
find_package(fmt REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(GTest REQUIRED)
# Meshes (assimp) and PNG I/O (OpenCV) for the renderer; OpenCV stays inside .cpp files.
find_package(assimp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d aruco calib3d video)
# Pose-graph optimization and bundle adjustment of `vkpose label` (label/); Ceres stays inside label/*.cpp.
find_package(Ceres REQUIRED)
find_program(GLSLANG glslangValidator REQUIRED)
# Data-parallel training across processes (`mpirun -np N vkpose train ...`): Open MPI from Debian (openmpi-bin,
# libopenmpi-dev). A build without it trains in one process.
option(VKPOSE_MPI "Build with MPI for data-parallel training (when found)" ON)
set(VKPOSE_WITH_MPI OFF)
if(VKPOSE_MPI)
  enable_language(C)  # FindMPI probes MPI's C interface, the one vkpose calls
  find_package(MPI COMPONENTS C)
  if(MPI_C_FOUND)
    set(VKPOSE_WITH_MPI ON)
  else()
    message(STATUS "MPI not found: data-parallel training off (apt-get install libopenmpi-dev openmpi-bin)")
  endif()
endif()

# Every shaders/<family>/<name>.comp becomes the kernel "<family>/<name>", embedded in vkpose_runtime.
include(cmake/shaders.cmake)
# Vulkan's graphics pipeline, the renderer's second reference and yardstick, has its own .vert/.frag shaders.
include(cmake/graphics_shaders.cmake)
include(cmake/layers.cmake)

# One static library per layer, each linking only to the layers below it (cmake/layers.cmake):
#   vkpose_runtime   device, memory, tensors, the step graph, autograd, planner, recorder, the kernel registry
#   vkpose_layers    ops (one family per file, its shaders under shaders/<family>) and modules
#   vkpose_render    meshes and the compute renderer
#   vkpose_data      dataset readers and writers, synthetic data, metrics
#   vkpose_models    the five papers' networks and their ResNet50/VGG19/ViT backbones
#   vkpose_label     the automatic labeler (Ceres and OpenCV's feature modules stay in it)
#   vkpose_trainers  training loops, tracking, weight I/O, tools; the `vkpose` executable (cli/, bench/)
add_subdirectory(runtime)
add_subdirectory(layers)
add_subdirectory(render)
add_subdirectory(data)
add_subdirectory(models)
add_subdirectory(label)
add_subdirectory(trainers)

enable_testing()
add_subdirectory(tests)
