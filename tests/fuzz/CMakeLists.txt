# Fuzz targets for vkpose's file readers, built with clang's libFuzzer, AddressSanitizer and UBSan, and the reader
# and writer unit tests (those that need no device) built with ASan and UBSan. A project of its own (the main build
# uses gcc): it compiles only the reader and writer sources and their small dependencies.
#   cmake -S tests/fuzz -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build/fuzz
# tests/fuzz/run.sh builds it, replays the regression inputs and fuzzes each target for a bounded time; the test
# fuzz.readers of the main build runs that script (option VKPOSE_FUZZ).
cmake_minimum_required(VERSION 3.25)
project(vkpose_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
get_filename_component(VKPOSE_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)

find_package(fmt REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)

set(sanitize -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
add_library(vkpose_readers STATIC
  ${VKPOSE_SOURCE_DIR}/runtime/atomic_file.cpp
  ${VKPOSE_SOURCE_DIR}/runtime/tensor.cpp
  ${VKPOSE_SOURCE_DIR}/data/bop.cpp
  ${VKPOSE_SOURCE_DIR}/data/bop_results.cpp
  ${VKPOSE_SOURCE_DIR}/data/event_camera.cpp
  ${VKPOSE_SOURCE_DIR}/data/json_doc.cpp
  ${VKPOSE_SOURCE_DIR}/data/ply.cpp
  ${VKPOSE_SOURCE_DIR}/data/rotation_check.cpp
  ${VKPOSE_SOURCE_DIR}/data/text_io.cpp
  ${VKPOSE_SOURCE_DIR}/render/ply_check.cpp
  ${VKPOSE_SOURCE_DIR}/trainers/io/safetensors.cpp)
target_include_directories(vkpose_readers PUBLIC ${VKPOSE_SOURCE_DIR})
target_compile_options(vkpose_readers PUBLIC -g -O1 ${sanitize})
target_link_libraries(vkpose_readers PUBLIC fmt::fmt Eigen3::Eigen nlohmann_json::nlohmann_json)

foreach(target bop_json results_csv safetensors events ply)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE vkpose_readers)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()

# The reader and writer tests under ASan and UBSan (every finding fatal): the same test files as the main build's.
find_package(GTest REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(assimp REQUIRED)
set(checked -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1)
add_executable(reader_tests
  ${VKPOSE_SOURCE_DIR}/runtime/atomic_file.cpp
  ${VKPOSE_SOURCE_DIR}/runtime/tensor.cpp
  ${VKPOSE_SOURCE_DIR}/data/bop.cpp
  ${VKPOSE_SOURCE_DIR}/data/bop_images.cpp
  ${VKPOSE_SOURCE_DIR}/data/bop_results.cpp
  ${VKPOSE_SOURCE_DIR}/data/cambridge.cpp
  ${VKPOSE_SOURCE_DIR}/data/event_camera.cpp
  ${VKPOSE_SOURCE_DIR}/data/event_image.cpp
  ${VKPOSE_SOURCE_DIR}/data/json_doc.cpp
  ${VKPOSE_SOURCE_DIR}/data/ply.cpp
  ${VKPOSE_SOURCE_DIR}/data/rotation_check.cpp
  ${VKPOSE_SOURCE_DIR}/data/text_io.cpp
  ${VKPOSE_SOURCE_DIR}/render/image_io.cpp
  ${VKPOSE_SOURCE_DIR}/render/mesh.cpp
  ${VKPOSE_SOURCE_DIR}/render/ply_check.cpp
  ${VKPOSE_SOURCE_DIR}/trainers/io/safetensors.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/bop_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/cambridge_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/event_camera_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/hostile_input_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/ply_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/data/text_io_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/render/mesh_hostile_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/runtime/atomic_file_test.cpp
  ${VKPOSE_SOURCE_DIR}/tests/trainers/safetensors_test.cpp)
target_include_directories(reader_tests PRIVATE ${VKPOSE_SOURCE_DIR} ${VKPOSE_SOURCE_DIR}/tests)
target_compile_options(reader_tests PRIVATE ${checked})
target_link_options(reader_tests PRIVATE -fsanitize=address,undefined)
target_link_libraries(reader_tests PRIVATE GTest::gtest_main fmt::fmt Eigen3::Eigen nlohmann_json::nlohmann_json
                                           assimp::assimp ${OpenCV_LIBS})
