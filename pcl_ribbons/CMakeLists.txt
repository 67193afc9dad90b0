add_library(pcl_ribbons
  src/estimation_stages.cpp
  src/ribbon_estimation.cpp
  src/ribbon_linker.cpp
  src/ribbon_statistics.cpp
  src/ribbon_io.cpp
  src/stroke_geometry.cpp
  src/svg_export.cpp
  src/ribbon_decimator.cpp
)
add_library(pcl_ribbons::pcl_ribbons ALIAS pcl_ribbons)

target_include_directories(pcl_ribbons PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(pcl_ribbons PUBLIC cxx_std_17)
target_compile_options(pcl_ribbons PRIVATE -Wall -Wextra)
target_link_libraries(pcl_ribbons
  PUBLIC pcl_common pcl_search pcl_kdtree pcl_features pcl_io OpenMP::OpenMP_CXX
  PRIVATE FLANN::FLANN)
set_target_properties(pcl_ribbons PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

install(TARGETS pcl_ribbons
  EXPORT pcl_ribbonsTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/pcl_ribbons DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# Rendering: VTK polydata, offscreen PNG and the PCLVisualizer layer (X display needed at run time).
find_package(X11 REQUIRED)
add_library(pcl_ribbons_render src/ribbon_render.cpp)
add_library(pcl_ribbons::pcl_ribbons_render ALIAS pcl_ribbons_render)
target_compile_options(pcl_ribbons_render PRIVATE -Wall -Wextra)
target_link_libraries(pcl_ribbons_render
  PUBLIC pcl_ribbons pcl_visualization
  PRIVATE X11::X11)
set_target_properties(pcl_ribbons_render PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
install(TARGETS pcl_ribbons_render
  EXPORT pcl_ribbonsTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
