# A downstream project that knows only the installed package. C++ alone on purpose: the package
# config turns C on for PCL's VTK dependency when the render component is asked for.
cmake_minimum_required(VERSION 3.16)
project(pcl_ribbons_consumer LANGUAGES CXX)
option(WITH_RENDER "Use the render component too" OFF)
if(WITH_RENDER)
  find_package(pcl_ribbons 0.3 REQUIRED COMPONENTS render)
else()
  find_package(pcl_ribbons 0.3 REQUIRED)
endif()
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE pcl_ribbons::pcl_ribbons)
if(WITH_RENDER)
  target_link_libraries(consumer PRIVATE pcl_ribbons::pcl_ribbons_render)
  target_compile_definitions(consumer PRIVATE WITH_RENDER)
endif()

# Other point types through the headers: pcl_ribbons::no_precompile brings what they need.
add_executable(consumer_no_precompile no_precompile.cpp)
target_link_libraries(consumer_no_precompile PRIVATE pcl_ribbons::no_precompile)
