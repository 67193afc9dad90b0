# The core: estimation, linking, decimation, statistics, strokes, SVG and PLY. PCL without VTK.
add_library(pcl_ribbons
  src/estimation_stages.cpp
  src/grid_knn.cpp
  src/direction_field.cpp
  src/ribbon_estimation.cpp
  src/ribbon_graph.cpp
  src/ribbon_linker.cpp
  src/ribbon_statistics.cpp
  src/ribbon_io.cpp
  src/stroke_geometry.cpp
  src/svg_export.cpp
  src/ribbon_decimator.cpp
  src/tiled_ribbons.cpp
  src/point_source.cpp
)
add_library(pcl_ribbons::pcl_ribbons ALIAS pcl_ribbons)
set(PCL_RIBBONS_GENERATED_INCLUDE "${CMAKE_CURRENT_BINARY_DIR}/include")
generate_export_header(pcl_ribbons
  EXPORT_MACRO_NAME PCL_RIBBONS_EXPORT
  EXPORT_FILE_NAME "${PCL_RIBBONS_GENERATED_INCLUDE}/pcl_ribbons/pcl_ribbons_export.h")

target_include_directories(pcl_ribbons PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PCL_RIBBONS_GENERATED_INCLUDE}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# nanoflann (header only, Debian's libnanoflann-dev) answers the k-nearest search; only the
# library's sources include it, so consumers do not need it.
find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp)
if(NOT NANOFLANN_INCLUDE_DIR)
  message(FATAL_ERROR "nanoflann.hpp not found: install libnanoflann-dev (scripts/setup-debian.sh) "
                      "or set NANOFLANN_INCLUDE_DIR")
endif()
target_include_directories(pcl_ribbons SYSTEM PRIVATE $<BUILD_INTERFACE:${NANOFLANN_INCLUDE_DIR}>)
target_compile_features(pcl_ribbons PUBLIC cxx_std_17)
target_link_libraries(pcl_ribbons
  PUBLIC pcl_common pcl_search pcl_kdtree pcl_features Eigen3::Eigen
  PRIVATE FLANN::FLANN $<BUILD_INTERFACE:pcl_ribbons_warnings>)
if(PCL_RIBBONS_WITH_OPENMP)
  target_link_libraries(pcl_ribbons PRIVATE OpenMP::OpenMP_CXX)
endif()
set_target_properties(pcl_ribbons PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

install(TARGETS pcl_ribbons
  EXPORT pcl_ribbonsTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/pcl_ribbons DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES "${PCL_RIBBONS_GENERATED_INCLUDE}/pcl_ribbons/pcl_ribbons_export.h"
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/pcl_ribbons)

if(NOT PCL_RIBBONS_BUILD_RENDER)
  return()
endif()

# The render component: VTK polydata, offscreen PNG, .vtp and the PCLVisualizer layer (an X
# display is needed at run time).
find_package(X11 REQUIRED)
find_package(VTK REQUIRED COMPONENTS IOXML CommonDataModel)
add_library(pcl_ribbons_render src/ribbon_render.cpp)
add_library(pcl_ribbons::pcl_ribbons_render ALIAS pcl_ribbons_render)
generate_export_header(pcl_ribbons_render
  EXPORT_MACRO_NAME PCL_RIBBONS_RENDER_EXPORT
  EXPORT_FILE_NAME "${PCL_RIBBONS_GENERATED_INCLUDE}/pcl_ribbons/pcl_ribbons_render_export.h")
target_link_libraries(pcl_ribbons_render
  PUBLIC pcl_ribbons pcl_visualization
  PRIVATE X11::X11 VTK::IOXML VTK::CommonDataModel $<BUILD_INTERFACE:pcl_ribbons_warnings>)
set_target_properties(pcl_ribbons_render PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
install(TARGETS pcl_ribbons_render
  EXPORT pcl_ribbons_renderTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES "${PCL_RIBBONS_GENERATED_INCLUDE}/pcl_ribbons/pcl_ribbons_render_export.h"
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/pcl_ribbons)
# The direction field's smoothing multiplies complex numbers in its inner loops: without this,
# GCC calls a library function for each product to recover infinities and NaNs by C99's Annex G
# (the values here are finite unit numbers).
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/direction_field.cpp PROPERTIES COMPILE_OPTIONS -fcx-limited-range)
endif()
