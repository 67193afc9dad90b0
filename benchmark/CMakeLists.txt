# Built by the normal build, never run as a test: run it by hand, or scripts/run-benchmarks.sh for five runs.
add_executable(ribbons_benchmark ribbons_benchmark.cpp)
target_link_libraries(ribbons_benchmark PRIVATE pcl_ribbons::pcl_ribbons pcl_features pcl_io)
target_compile_options(ribbons_benchmark PRIVATE -Wall -Wextra)
target_include_directories(ribbons_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/test "${PCL_RIBBONS_PRIVATE_INCLUDE}")
target_compile_definitions(ribbons_benchmark PRIVATE
  PCL_RIBBONS_BENCHMARK_MESH="${PROJECT_SOURCE_DIR}/test/data/bun_zipper.ply")

# The judged clouds as PCD files, for the picture scripts.
add_executable(make_clouds make_clouds.cpp)
target_link_libraries(make_clouds PRIVATE pcl_ribbons::pcl_ribbons pcl_io)
target_compile_options(make_clouds PRIVATE -Wall -Wextra)
target_include_directories(make_clouds PRIVATE ${PROJECT_SOURCE_DIR}/test)
target_compile_definitions(make_clouds PRIVATE
  PCL_RIBBONS_BENCHMARK_MESH="${PROJECT_SOURCE_DIR}/test/data/bun_zipper.ply")
# The drawing stage alone on a ribbons PLY (repeatable under callgrind).
add_executable(drawing_benchmark drawing_benchmark.cpp)
target_link_libraries(drawing_benchmark PRIVATE pcl_ribbons::pcl_ribbons)
target_compile_options(drawing_benchmark PRIVATE -Wall -Wextra)
# The normals' accuracy on the judged clouds, ours against PCL's (docs/design.md, "H_p and the weight").
add_executable(normals_benchmark normals_benchmark.cpp)
target_link_libraries(normals_benchmark PRIVATE pcl_ribbons::pcl_ribbons pcl_features pcl_io pcl_search)
target_compile_options(normals_benchmark PRIVATE -Wall -Wextra)
target_include_directories(normals_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/test)
target_compile_definitions(normals_benchmark PRIVATE
  PCL_RIBBONS_BENCHMARK_MESH="${PROJECT_SOURCE_DIR}/test/data/bun_zipper.ply"
  PCL_RIBBONS_TEST_DATA="${PROJECT_SOURCE_DIR}/test/data")
