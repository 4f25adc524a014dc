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

# Every shaders/<family>/<name>.comp becomes the kernel "<family>/<name>", embedded in the library.
include(cmake/shaders.cmake)
vkpose_embed_shaders(vkpose_shaders ${CMAKE_SOURCE_DIR}/shaders)

file(GLOB VKPOSE_RUNTIME_SOURCES CONFIGURE_DEPENDS runtime/*.cpp)
file(GLOB VKPOSE_LAYER_SOURCES CONFIGURE_DEPENDS layers/*.cpp layers/ops/*.cpp render/*.cpp data/*.cpp)
file(GLOB VKPOSE_MODEL_SOURCES CONFIGURE_DEPENDS models/*.cpp)
file(GLOB VKPOSE_TRAINER_SOURCES CONFIGURE_DEPENDS trainers/*.cpp)
# The command line (main, commands, *_command.cpp, bench*.cpp) builds into the executable, not the library.
set(VKPOSE_CLI_SOURCES ${VKPOSE_TRAINER_SOURCES})
list(FILTER VKPOSE_CLI_SOURCES INCLUDE REGEX ".*/(main|commands|[a-z_]*_command|bench[a-z0-9_]*)\\.cpp$")
list(REMOVE_ITEM VKPOSE_TRAINER_SOURCES ${VKPOSE_CLI_SOURCES})

add_library(vkpose STATIC ${VKPOSE_RUNTIME_SOURCES} ${VKPOSE_LAYER_SOURCES} ${VKPOSE_MODEL_SOURCES}
                          ${VKPOSE_TRAINER_SOURCES})
target_include_directories(vkpose PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(vkpose PUBLIC Vulkan::Vulkan fmt::fmt PRIVATE vkpose_shaders Eigen3::Eigen assimp::assimp ${OpenCV_LIBS}
                                                     nlohmann_json::nlohmann_json)
# Vulkan's graphics pipeline, the renderer's second reference and yardstick, has its own .vert/.frag shaders.
include(cmake/graphics_shaders.cmake)
vkpose_graphics_shaders(vkpose_graphics_shaders ${CMAKE_SOURCE_DIR}/shaders/render/graphics)
add_dependencies(vkpose vkpose_graphics_shaders)
target_include_directories(vkpose PRIVATE ${vkpose_graphics_shaders_DIR})

# OpenBLAS only serves `vkpose bench gemm` as the CPU yardstick.
find_library(OPENBLAS_LIB openblas PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread NO_DEFAULT_PATH)
find_path(OPENBLAS_INCLUDE cblas.h PATHS /usr/include/x86_64-linux-gnu/openblas-pthread NO_DEFAULT_PATH)

# The automatic labeler (label/): its own library so Ceres' and OpenCV's feature modules reach only these files.
file(GLOB VKPOSE_LABEL_SOURCES CONFIGURE_DEPENDS label/*.cpp)
add_library(vkpose_label STATIC ${VKPOSE_LABEL_SOURCES})
target_link_libraries(vkpose_label PUBLIC vkpose PRIVATE Eigen3::Eigen Ceres::ceres ${OpenCV_LIBS} fmt::fmt)

add_executable(vkpose_cli ${VKPOSE_CLI_SOURCES})
set_target_properties(vkpose_cli PROPERTIES OUTPUT_NAME vkpose)
target_link_libraries(vkpose_cli PRIVATE vkpose vkpose_label CLI11::CLI11 Eigen3::Eigen)
if(OPENBLAS_LIB AND OPENBLAS_INCLUDE)
  target_compile_definitions(vkpose_cli PRIVATE VKPOSE_HAVE_OPENBLAS=1)
  target_include_directories(vkpose_cli PRIVATE ${OPENBLAS_INCLUDE})
  target_link_libraries(vkpose_cli PRIVATE ${OPENBLAS_LIB})
endif()

enable_testing()
add_subdirectory(tests)
