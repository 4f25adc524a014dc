include(GoogleTest)
file(GLOB_RECURSE VKPOSE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(vkpose_tests ${VKPOSE_TEST_SOURCES} test_main.cpp op_harness.cpp)
target_include_directories(vkpose_tests PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vkpose_tests PRIVATE vkpose GTest::gtest Eigen3::Eigen)

# Every test runs with the Khronos validation layer; a validation error fails the test (see test_main.cpp).
gtest_discover_tests(vkpose_tests PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1" DISCOVERY_TIMEOUT 60)
# The op harness again with the GPU kernel variants (shared-memory tiles, subgroup reductions) forced,
# so they are checked on lavapipe too ...
gtest_discover_tests(vkpose_tests TEST_PREFIX "gpu_kernels:" TEST_FILTER "Ops/*"
                     PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;VKPOSE_KERNEL_PROFILE=gpu" DISCOVERY_TIMEOUT 60)
# ... and both variants with 128-bit vectors, where lavapipe reports subgroup size 4 instead of 8.
gtest_discover_tests(vkpose_tests TEST_PREFIX "subgroup4:" TEST_FILTER "Ops/*"
                     PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;LP_NATIVE_VECTOR_WIDTH=128" DISCOVERY_TIMEOUT 60)
gtest_discover_tests(vkpose_tests TEST_PREFIX "gpu_kernels_subgroup4:" TEST_FILTER "Ops/*"
                     PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;LP_NATIVE_VECTOR_WIDTH=128;VKPOSE_KERNEL_PROFILE=gpu"
                     DISCOVERY_TIMEOUT 60)
# The paths lavapipe would not take by itself: staging copies instead of mapped memory, and pre-allocated
# descriptor sets instead of push descriptors.
gtest_discover_tests(vkpose_tests TEST_PREFIX "staging_and_sets:" TEST_FILTER "CompiledStep*:Graph*:Mlp*"
                     PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;VKPOSE_FORCE_STAGING=1;VKPOSE_NO_PUSH_DESCRIPTORS=1"
                     DISCOVERY_TIMEOUT 60)
