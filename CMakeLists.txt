cmake_minimum_required(VERSION 3.16)
# C as well as C++: PCL's config pulls VTK's, which needs the target MPI::MPI_C.
project(pcl_ribbons VERSION 0.1.0 LANGUAGES C CXX)

option(PCL_RIBBONS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(PCL_RIBBONS_BUILD_BENCHMARKS "Build ribbons_benchmark" ON)
option(PCL_RIBBONS_BUILD_APPS "Build pcd_to_ribbons and ribbons_viewer" ON)
option(BUILD_SHARED_LIBS "Build pcl_ribbons as a shared library" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(PCL 1.13 REQUIRED COMPONENTS common io search kdtree features visualization)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_subdirectory(pcl_ribbons)

if(PCL_RIBBONS_BUILD_APPS)
  add_subdirectory(apps)
endif()

if(PCL_RIBBONS_BUILD_BENCHMARKS)
  add_subdirectory(benchmark)
endif()

if(PCL_RIBBONS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

# The exported package: find_package(pcl_ribbons) gives pcl_ribbons::pcl_ribbons.
set(PCL_RIBBONS_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/pcl_ribbons")
install(EXPORT pcl_ribbonsTargets
        NAMESPACE pcl_ribbons::
        DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
configure_package_config_file(cmake/pcl_ribbonsConfig.cmake.in
                              "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfig.cmake"
                              INSTALL_DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfigVersion.cmake"
                                 COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfigVersion.cmake"
        DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
install(FILES package.xml DESTINATION "${CMAKE_INSTALL_DATADIR}/pcl_ribbons")
