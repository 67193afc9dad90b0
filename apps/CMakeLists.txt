find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# What both tools (and the Python module, python/) share: running a tool, the input, the stages,
# cameras and styles, the picture, the options. Position-independent, as every target here.
add_library(ribbons_app_common STATIC
  app_common.cpp
  camera_file.cpp
  camera_style.cpp
  input_check.cpp
  load_input.cpp
  output_files.cpp
  picture.cpp
  pipeline.cpp
  shared_options.cpp)
target_link_libraries(ribbons_app_common
  PUBLIC pcl_ribbons::pcl_ribbons pcl_ribbons::pcl_ribbons_render pcl_io CLI11::CLI11
  PRIVATE pcl_ribbons_warnings)

# pcd_to_ribbons' parts (pcd_to_ribbons.h); pcd_to_ribbons.cpp holds both programs' main().
set(PCD_TO_RIBBONS_SOURCES
  pcd_to_ribbons.cpp
  frames_pcd.cpp
  request.cpp
  stats_report.cpp
  tiled_picture.cpp
  tiled_run.cpp
  tiled_writers.cpp
  whole_run.cpp)

add_executable(pcd_to_ribbons ${PCD_TO_RIBBONS_SOURCES})
target_link_libraries(pcd_to_ribbons PRIVATE
  ribbons_app_common pcl_ribbons::pcl_ribbons_render nlohmann_json::nlohmann_json
  pcl_ribbons_warnings)
target_compile_definitions(pcd_to_ribbons PRIVATE PCL_RIBBONS_VERSION="${PROJECT_VERSION}")
install(TARGETS pcd_to_ribbons RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The tiles over MPI (docs/design.md, "Tiles"): built where OpenMPI is found.
find_package(MPI COMPONENTS CXX QUIET)
if(MPI_CXX_FOUND)
  add_executable(pcd_to_ribbons_mpi ${PCD_TO_RIBBONS_SOURCES} mpi_exchange.cpp)
  target_link_libraries(pcd_to_ribbons_mpi PRIVATE
    ribbons_app_common pcl_ribbons::pcl_ribbons_render nlohmann_json::nlohmann_json MPI::MPI_CXX
    pcl_ribbons_warnings)
  target_compile_definitions(pcd_to_ribbons_mpi PRIVATE
    PCL_RIBBONS_VERSION="${PROJECT_VERSION}" PCL_RIBBONS_MPI)
  install(TARGETS pcd_to_ribbons_mpi RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
else()
  message(STATUS "OpenMPI not found: pcd_to_ribbons_mpi is not built (libopenmpi-dev)")
endif()

add_executable(ribbons_viewer ribbons_viewer.cpp)
target_link_libraries(ribbons_viewer PRIVATE
  ribbons_app_common pcl_ribbons::pcl_ribbons_render pcl_ribbons_warnings)
install(TARGETS ribbons_viewer RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
