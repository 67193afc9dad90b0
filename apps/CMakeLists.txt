add_library(ribbons_app_common STATIC app_common.cpp output_files.cpp)
target_link_libraries(ribbons_app_common PUBLIC pcl_ribbons::pcl_ribbons pcl_io)
target_compile_options(ribbons_app_common PRIVATE -Wall -Wextra)

find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_executable(pcd_to_ribbons pcd_to_ribbons.cpp)
target_link_libraries(pcd_to_ribbons PRIVATE
  ribbons_app_common pcl_ribbons::pcl_ribbons_render CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(pcd_to_ribbons PRIVATE -Wall -Wextra)

install(TARGETS pcd_to_ribbons RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

add_executable(ribbons_viewer ribbons_viewer.cpp)
target_link_libraries(ribbons_viewer PRIVATE ribbons_app_common pcl_ribbons::pcl_ribbons_render CLI11::CLI11)
target_compile_options(ribbons_viewer PRIVATE -Wall -Wextra)
install(TARGETS ribbons_viewer RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
