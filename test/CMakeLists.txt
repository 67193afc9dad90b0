find_package(GTest REQUIRED)
include(GoogleTest)

# One test executable per file, discovered by ctest.
function(pcl_ribbons_add_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE pcl_ribbons::pcl_ribbons GTest::gtest_main ${ARGN})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  target_compile_definitions(${name} PRIVATE
    PCL_RIBBONS_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

pcl_ribbons_add_test(test_ribbon_frame)
pcl_ribbons_add_test(test_ribbon_estimation)
