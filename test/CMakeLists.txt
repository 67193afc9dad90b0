find_package(GTest REQUIRED)

# The stage headers parse with Eigen alone: built with no PCL include directory at all.
add_library(header_check OBJECT header_check.cpp)
get_target_property(_eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(header_check PRIVATE
  ${PROJECT_SOURCE_DIR}/pcl_ribbons/include ${PROJECT_BINARY_DIR}/pcl_ribbons/include
  ${_eigen_includes})
target_compile_features(header_check PRIVATE cxx_std_17)
include(GoogleTest)

# One test executable per file, discovered by ctest.
function(pcl_ribbons_add_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE
    pcl_ribbons::pcl_ribbons pcl_io GTest::gtest_main pcl_ribbons_warnings ${ARGN})
  target_compile_definitions(${name} PRIVATE
    PCL_RIBBONS_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
  # White-box tests of single stages read the library's internal headers.
  target_include_directories(${name} PRIVATE "${PCL_RIBBONS_PRIVATE_INCLUDE}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

pcl_ribbons_add_test(test_ribbon_frame)
pcl_ribbons_add_test(test_ribbon_estimation)
pcl_ribbons_add_test(test_direction_field)
# With PCL_NO_PRECOMPILE, PCL's own kd-tree headers instantiate FLANN code that needs lz4.
pcl_ribbons_add_test(test_no_precompile FLANN::FLANN lz4 $<$<BOOL:${PCL_RIBBONS_WITH_OPENMP}>:OpenMP::OpenMP_CXX>)

# A downstream project that knows only the installed package: with the render component, and
# with the core alone while VTK's config cannot be found (find_package(VTK) disabled).
foreach(kind render core)
  add_test(NAME package.find_package_consumer_${kind}
    COMMAND ${CMAKE_COMMAND}
      -DBUILD_DIR=${PROJECT_BINARY_DIR}
      -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_${kind}
      -DKIND=${kind}
      "-DSANITIZE=${PCL_RIBBONS_SANITIZE}"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
  set_tests_properties(package.find_package_consumer_${kind} PROPERTIES TIMEOUT 600
                       RESOURCE_LOCK install_prefix)
endforeach()

# package.xml: rosdep keys that exist, every find_package declared (python3-catkin-pkg).
# Debian's python3, which has python3-catkin-pkg (a pyenv or venv python3 first on PATH may not).
find_program(PCL_RIBBONS_SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT PCL_RIBBONS_SYSTEM_PYTHON3)
  find_program(PCL_RIBBONS_SYSTEM_PYTHON3 NAMES python3 REQUIRED)
endif()
add_test(NAME package.package_xml
  COMMAND ${PCL_RIBBONS_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_package_xml.py
    ${PROJECT_SOURCE_DIR})
pcl_ribbons_add_test(test_ribbon_linker)
pcl_ribbons_add_test(test_ribbon_quality)
find_package(VTK REQUIRED COMPONENTS IOXML CommonDataModel)
pcl_ribbons_add_test(test_ribbon_io pcl_ribbons::pcl_ribbons_render VTK::IOXML VTK::CommonDataModel)
pcl_ribbons_add_test(test_stroke_geometry)
pcl_ribbons_add_test(test_render pcl_ribbons::pcl_ribbons_render)
find_package(tinyxml2 REQUIRED)
pcl_ribbons_add_test(test_svg pcl_ribbons::pcl_ribbons_render tinyxml2::tinyxml2)
find_package(nlohmann_json 3 REQUIRED)
pcl_ribbons_add_test(test_pcd_to_ribbons tinyxml2::tinyxml2 nlohmann_json::nlohmann_json)
target_compile_definitions(test_pcd_to_ribbons PRIVATE PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>")
add_dependencies(test_pcd_to_ribbons pcd_to_ribbons)
target_compile_definitions(test_pcd_to_ribbons PRIVATE RIBBONS_VIEWER="$<TARGET_FILE:ribbons_viewer>")
add_dependencies(test_pcd_to_ribbons ribbons_viewer)
pcl_ribbons_add_test(test_ribbon_decimator)
pcl_ribbons_add_test(test_tiled_ribbons)
pcl_ribbons_add_test(test_tiled_inputs)
target_compile_definitions(test_tiled_inputs PRIVATE PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>")
add_dependencies(test_tiled_inputs pcd_to_ribbons)
pcl_ribbons_add_test(test_tiled_pictures pcl_ribbons::pcl_ribbons_render)
target_compile_definitions(test_tiled_pictures PRIVATE PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>")
add_dependencies(test_tiled_pictures pcd_to_ribbons)
pcl_ribbons_add_test(test_tiled_outputs pcl_ribbons::pcl_ribbons_render VTK::IOXML VTK::CommonDataModel)
find_program(RSVG_CONVERT rsvg-convert)
target_compile_definitions(test_tiled_outputs PRIVATE PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>"
  RSVG_CONVERT="${RSVG_CONVERT}")
add_dependencies(test_tiled_outputs pcd_to_ribbons)
pcl_ribbons_add_test(test_hostile_inputs)
target_compile_definitions(test_hostile_inputs PRIVATE
  PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>" RIBBONS_VIEWER="$<TARGET_FILE:ribbons_viewer>")
add_dependencies(test_hostile_inputs pcd_to_ribbons ribbons_viewer)
pcl_ribbons_add_test(test_hostile_round_two)
target_compile_definitions(test_hostile_round_two PRIVATE
  PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>" RIBBONS_VIEWER="$<TARGET_FILE:ribbons_viewer>")
add_dependencies(test_hostile_round_two pcd_to_ribbons ribbons_viewer)
find_package(VTK REQUIRED COMPONENTS FiltersCore FiltersHybrid IOPLY IOImage RenderingCore RenderingOpenGL2)
pcl_ribbons_add_test(test_one_rendering_path pcl_ribbons::pcl_ribbons_render
  VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
# rsvg-convert (Debian's librsvg2-bin) rasterises the SVG to compare it with the PNG.
find_program(RSVG_CONVERT rsvg-convert)
target_compile_definitions(test_one_rendering_path PRIVATE
  PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>" RIBBONS_VIEWER="$<TARGET_FILE:ribbons_viewer>"
  RSVG_CONVERT="${RSVG_CONVERT}")
add_dependencies(test_one_rendering_path pcd_to_ribbons ribbons_viewer)
# VTK 9's object factories (the OpenGL render window) register only through its autoinit.
vtk_module_autoinit(TARGETS test_one_rendering_path
  MODULES VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
pcl_ribbons_add_test(test_camera_pen_light pcl_ribbons::pcl_ribbons_render
  VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
target_compile_definitions(test_camera_pen_light PRIVATE
  PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>" RIBBONS_VIEWER="$<TARGET_FILE:ribbons_viewer>")
add_dependencies(test_camera_pen_light pcd_to_ribbons ribbons_viewer)
vtk_module_autoinit(TARGETS test_camera_pen_light
  MODULES VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
pcl_ribbons_add_test(test_scan_silhouettes pcl_ribbons::pcl_ribbons_render
  VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
target_compile_definitions(test_scan_silhouettes PRIVATE
  PCD_TO_RIBBONS="$<TARGET_FILE:pcd_to_ribbons>")
add_dependencies(test_scan_silhouettes pcd_to_ribbons)
vtk_module_autoinit(TARGETS test_scan_silhouettes
  MODULES VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
# Not a test: scores a picture against bun_zipper's mesh (scripts/score-pictures.sh).
add_executable(score_picture score_picture.cpp)
target_link_libraries(score_picture PRIVATE pcl_ribbons::pcl_ribbons pcl_io
  VTK::FiltersCore VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)
target_compile_definitions(score_picture PRIVATE
  MESH_PATH="${CMAKE_CURRENT_SOURCE_DIR}/data/bun_zipper.ply")
vtk_module_autoinit(TARGETS score_picture
  MODULES VTK::FiltersHybrid VTK::IOPLY VTK::IOImage VTK::RenderingCore VTK::RenderingOpenGL2)

# The tiles over MPI: two ranks against one process (docs/design.md, "Tiles").
if(TARGET pcd_to_ribbons_mpi AND TARGET make_clouds)
  add_test(NAME mpi.two_ranks_write_the_same_bytes
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/run_mpi_test.sh
      $<TARGET_FILE:pcd_to_ribbons> $<TARGET_FILE:pcd_to_ribbons_mpi> $<TARGET_FILE:make_clouds>
      ${CMAKE_CURRENT_BINARY_DIR}/mpi_scratch)
  set_tests_properties(mpi.two_ranks_write_the_same_bytes PROPERTIES TIMEOUT 600)
  add_test(NAME mpi.v_ribbons_linked_on_rank_one_give_the_same_bytes
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/run_mpi_ranks_test.sh
      $<TARGET_FILE:pcd_to_ribbons> $<TARGET_FILE:pcd_to_ribbons_mpi> $<TARGET_FILE:make_clouds>
      ${CMAKE_CURRENT_BINARY_DIR}/mpi_ranks_scratch
      ${CMAKE_CURRENT_SOURCE_DIR}/data/table_scene_mug_stereo_textured.pcd)
  set_tests_properties(mpi.v_ribbons_linked_on_rank_one_give_the_same_bytes PROPERTIES TIMEOUT 600)
endif()
