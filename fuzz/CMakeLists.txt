# libFuzzer needs clang: -DCMAKE_CXX_COMPILER=clang++ -DPCL_RIBBONS_BUILD_FUZZ=ON.
add_executable(fuzz_headers fuzz_headers.cpp ${PROJECT_SOURCE_DIR}/apps/input_check.cpp)
target_include_directories(fuzz_headers PRIVATE ${PROJECT_SOURCE_DIR}/apps)
target_compile_options(fuzz_headers PRIVATE -fsanitize=fuzzer,address,undefined -g)
target_link_options(fuzz_headers PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_headers PRIVATE pcl_ribbons::pcl_ribbons CLI11::CLI11)
