# A downstream project that knows only the installed package. C++ alone on purpose: the package
# config turns C on for PCL's VTK dependency.
cmake_minimum_required(VERSION 3.16)
project(pcl_ribbons_consumer LANGUAGES CXX)
find_package(pcl_ribbons 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE pcl_ribbons::pcl_ribbons)
