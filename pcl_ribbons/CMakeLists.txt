# The core: estimation, linking, decimation, statistics, strokes, SVG and PLY. PCL without VTK.
add_library(pcl_ribbons
  src/support.cpp
  # The estimation (§3.1): the stage list and a file a stage.
  src/estimation/pipeline.cpp
  src/estimation/outliers.cpp
  src/estimation/ribbon_estimation.cpp
  src/estimation/spatial_order.cpp
  src/estimation/neighbours.cpp
  src/estimation/grid_knn.cpp
  src/estimation/depth_steps.cpp
  src/estimation/local_frames.cpp
  src/estimation/normal_signs.cpp
  src/estimation/strays.cpp
  src/estimation/two_layers.cpp
  src/estimation/direction_field.cpp
  src/estimation/alignment.cpp
  src/estimation/links.cpp
  # Ribbons (§3.2) and their levels of detail (§4).
  src/ribbons/ribbon_graph.cpp
  src/ribbons/ribbon_linker.cpp
  src/ribbons/blocks_ahead.cpp
  src/ribbons/ribbon_decimator.cpp
  src/ribbons/ribbon_statistics.cpp
  # Strokes (§5) and their SVG.
  src/strokes/camera.cpp
  src/strokes/stroke_layout.cpp
  src/strokes/view_widths.cpp
  src/strokes/runs.cpp
  src/strokes/thinning.cpp
  src/strokes/strips.cpp
  src/strokes/contours.cpp
  src/strokes/build_strokes.cpp
  src/strokes/svg_export.cpp
  # Tiles: clouds larger than memory.
  src/tiles/tiled_ribbons.cpp
  src/tiles/tiled_run.cpp
  src/tiles/tile_bins.cpp
  src/tiles/tile_halo.cpp
  src/tiles/tile_outliers.cpp
  src/tiles/tile_rounds.cpp
  src/tiles/tile_size.cpp
  src/tiles/point_source.cpp
  # Files.
  src/io/ribbon_io.cpp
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
# The parts' internal headers ("estimation/stages.h", ...): the library's sources, and the tests
# and benchmarks that check its stages on their own.
set(PCL_RIBBONS_PRIVATE_INCLUDE "${CMAKE_CURRENT_SOURCE_DIR}/src" CACHE INTERNAL "")
target_include_directories(pcl_ribbons PRIVATE "${PCL_RIBBONS_PRIVATE_INCLUDE}")
# nanoflann (header only, Debian's libnanoflann-dev) answers the k-nearest search; only the
# library's sources include it, so consumers do not need it.
find_package(nanoflann REQUIRED)
target_compile_features(pcl_ribbons PUBLIC cxx_std_17)
target_link_libraries(pcl_ribbons
  PUBLIC pcl_common pcl_search pcl_kdtree pcl_features Eigen3::Eigen
  PRIVATE FLANN::FLANN $<BUILD_INTERFACE:nanoflann::nanoflann>
          $<BUILD_INTERFACE:pcl_ribbons_warnings>)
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

# The direction field's smoothing multiplies complex numbers in its inner loops: without this,
# GCC calls a library function for each product to recover infinities and NaNs by C99's Annex G
# (the values here are finite unit numbers).
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/estimation/direction_field.cpp PROPERTIES COMPILE_OPTIONS -fcx-limited-range)
endif()

if(NOT PCL_RIBBONS_BUILD_RENDER)
  return()
endif()

# The render component: VTK polydata, offscreen PNG, .vtp and the PCLVisualizer layer (an X
# display is needed at run time).
find_package(X11 REQUIRED)
find_package(VTK REQUIRED COMPONENTS IOXML CommonDataModel)
add_library(pcl_ribbons_render src/render/ribbon_render.cpp)
add_library(pcl_ribbons::pcl_ribbons_render ALIAS pcl_ribbons_render)
generate_export_header(pcl_ribbons_render
  EXPORT_MACRO_NAME PCL_RIBBONS_RENDER_EXPORT
  EXPORT_FILE_NAME "${PCL_RIBBONS_GENERATED_INCLUDE}/pcl_ribbons/pcl_ribbons_render_export.h")
target_link_libraries(pcl_ribbons_render
  PUBLIC pcl_ribbons pcl_visualization
  PRIVATE X11::X11 VTK::IOXML VTK::CommonDataModel $<BUILD_INTERFACE:pcl_ribbons_warnings>)
target_include_directories(pcl_ribbons_render PRIVATE "${PCL_RIBBONS_PRIVATE_INCLUDE}")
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
