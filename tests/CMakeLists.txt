include(GoogleTest)
file(GLOB_RECURSE VKPOSE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(vkpose_tests ${VKPOSE_TEST_SOURCES} test_main.cpp op_harness.cpp)
target_include_directories(vkpose_tests PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vkpose_tests PRIVATE vkpose GTest::gtest Eigen3::Eigen)
# Every test runs with the Khronos validation layer; a validation error fails the test (see test_main.cpp).
gtest_discover_tests(vkpose_tests PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1" DISCOVERY_TIMEOUT 60)
