cmake_minimum_required(VERSION 3.16)
# C as well as C++: PCL's visualization config pulls VTK's, which needs the target MPI::MPI_C.
project(pcl_ribbons VERSION 0.3.0 LANGUAGES C CXX)

option(BUILD_TESTING "Build the GoogleTest suite (ctest)" ON)
option(PCL_RIBBONS_BUILD_RENDER
       "Build the render component (VTK: PNG, .vtp, the PCLVisualizer layer) and the tools" ON)
option(PCL_RIBBONS_BUILD_BENCHMARKS "Build ribbons_benchmark" ON)
option(PCL_RIBBONS_BUILD_APPS "Build pcd_to_ribbons and ribbons_viewer (needs the render component)"
       ON)
option(BUILD_SHARED_LIBS "Build pcl_ribbons as a shared library" ON)
option(PCL_RIBBONS_BUILD_PYTHON
       "Build the Python module pcl_ribbons where pybind11 is found (python/; needs the tools)" ON)
option(PCL_RIBBONS_BUILD_FUZZ "Build the libFuzzer target for the header check (needs clang)" OFF)
set(PCL_RIBBONS_SANITIZE "" CACHE STRING
    "Sanitizers for every target, as -fsanitize takes them (address,undefined); empty: none")

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
if(PCL_RIBBONS_BUILD_APPS AND NOT PCL_RIBBONS_BUILD_RENDER)
  message(STATUS "pcl_ribbons: the tools need the render component; they are not built")
  set(PCL_RIBBONS_BUILD_APPS OFF)
endif()

if(PCL_RIBBONS_SANITIZE)
  add_compile_options(-fsanitize=${PCL_RIBBONS_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${PCL_RIBBONS_SANITIZE})
  add_compile_definitions(PCL_RIBBONS_SANITIZED)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(GenerateExportHeader)

# One find_package(PCL): PCL's config cannot be asked twice in one directory. The core needs
# no VTK; io and visualization (which bring VTK) only come with the render component.
set(PCL_RIBBONS_PCL_CORE_COMPONENTS common search kdtree features)
set(_pcl_components ${PCL_RIBBONS_PCL_CORE_COMPONENTS})
if(PCL_RIBBONS_BUILD_RENDER OR PCL_RIBBONS_BUILD_BENCHMARKS)
  list(APPEND _pcl_components io visualization)
endif()
find_package(PCL 1.13 REQUIRED COMPONENTS ${_pcl_components})
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# OpenMP where found: without it every stage runs on one thread, with the same results.
find_package(OpenMP COMPONENTS CXX)
set(PCL_RIBBONS_WITH_OPENMP ${OpenMP_CXX_FOUND})

# The warnings every target of this project compiles with, in one place.
add_library(pcl_ribbons_warnings INTERFACE)
target_compile_options(pcl_ribbons_warnings INTERFACE -Wall -Wextra)

add_subdirectory(pcl_ribbons)

if(PCL_RIBBONS_BUILD_APPS)
  add_subdirectory(apps)
endif()

if(PCL_RIBBONS_BUILD_BENCHMARKS)
  add_subdirectory(benchmark)
endif()

if(BUILD_TESTING)
  enable_testing()
  add_subdirectory(test)
endif()

if(PCL_RIBBONS_BUILD_APPS AND PCL_RIBBONS_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(PCL_RIBBONS_BUILD_FUZZ)
  find_package(CLI11 REQUIRED)
  add_subdirectory(fuzz)
endif()

# The exported package: find_package(pcl_ribbons) gives pcl_ribbons::pcl_ribbons;
# find_package(pcl_ribbons COMPONENTS render) adds pcl_ribbons::pcl_ribbons_render.
set(PCL_RIBBONS_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/pcl_ribbons")
install(EXPORT pcl_ribbonsTargets
        NAMESPACE pcl_ribbons::
        DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
if(PCL_RIBBONS_BUILD_RENDER)
  install(EXPORT pcl_ribbons_renderTargets
          NAMESPACE pcl_ribbons::
          DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
endif()
configure_package_config_file(cmake/pcl_ribbonsConfig.cmake.in
                              "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfig.cmake"
                              INSTALL_DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfigVersion.cmake"
                                 COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/pcl_ribbonsConfigVersion.cmake"
        DESTINATION "${PCL_RIBBONS_CMAKE_DIR}")
install(FILES package.xml DESTINATION "${CMAKE_INSTALL_DATADIR}/pcl_ribbons")
