# The Python module pcl_ribbons (pybind11): pcd_to_ribbons' stages, statistics and pictures on
# numpy arrays (docs/python.md). Built where pybind11 and Python's headers are found; it links the
# tools' shared code (ribbons_app_common), so it comes with the tools.

# Debian's python3, which has numpy (a pyenv or venv python3 first on PATH may not): the module is
# built for it and its tests run with it. -DPython3_EXECUTABLE=... chooses another.
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH
      "The Python the module is built for and tested with")
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "pybind11 or Python's headers not found: the Python module is not built "
                 "(pybind11-dev python3-dev)")
  return()
endif()

pybind11_add_module(pcl_ribbons_python module.cpp)
# The module's own name (import pcl_ribbons); the C++ library is libpcl_ribbons.so.
set_target_properties(pcl_ribbons_python PROPERTIES
  OUTPUT_NAME pcl_ribbons
  LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}")
target_include_directories(pcl_ribbons_python PRIVATE "${PROJECT_SOURCE_DIR}/apps")
target_link_libraries(pcl_ribbons_python PRIVATE
  ribbons_app_common pcl_ribbons::pcl_ribbons_render pcl_ribbons_warnings)
target_compile_definitions(pcl_ribbons_python PRIVATE PCL_RIBBONS_VERSION="${PROJECT_VERSION}")

# Installed into the interpreter's site-packages below the prefix (lib/python3.11/dist-packages
# on Debian for /usr/local), finding the libraries relative to itself under any --prefix.
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import sysconfig; print(sysconfig.get_path('platlib'))"
  OUTPUT_VARIABLE _site OUTPUT_STRIP_TRAILING_WHITESPACE)
file(RELATIVE_PATH _site_in_prefix "${CMAKE_INSTALL_PREFIX}" "${_site}")
if(_site_in_prefix MATCHES "^\\.\\./" OR IS_ABSOLUTE "${_site_in_prefix}" OR NOT _site)
  set(_site_in_prefix
      "${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages")
endif()
set(PCL_RIBBONS_PYTHON_INSTALL_DIR "${_site_in_prefix}" CACHE STRING
    "Where cmake --install puts the Python module, relative to the prefix")
file(RELATIVE_PATH _libs_from_module "/prefix/${PCL_RIBBONS_PYTHON_INSTALL_DIR}"
     "/prefix/${CMAKE_INSTALL_LIBDIR}")
set_target_properties(pcl_ribbons_python PROPERTIES INSTALL_RPATH "$ORIGIN/${_libs_from_module}")
install(TARGETS pcl_ribbons_python LIBRARY DESTINATION "${PCL_RIBBONS_PYTHON_INSTALL_DIR}")
message(STATUS "pcl_ribbons: the Python module for ${Python3_EXECUTABLE}, installed into "
               "<prefix>/${PCL_RIBBONS_PYTHON_INSTALL_DIR}")

if(NOT BUILD_TESTING)
  return()
endif()

# Under -DPCL_RIBBONS_SANITIZE=address the module needs ASan's runtime in the interpreter, which is
# not built with it: the Python tests preload GCC's libasan (ASan refuses to start otherwise), and
# libstdc++ with it (else ASan's __cxa_throw finds no real one and the first exception aborts).
set(_python_preload "")
if(PCL_RIBBONS_SANITIZE MATCHES "address")
  foreach(_lib libasan.so libstdc++.so)
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=${_lib}
                    OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(NOT IS_ABSOLUTE "${_path}" OR NOT EXISTS "${_path}")
      message(WARNING "pcl_ribbons: no ${_lib} from ${CMAKE_CXX_COMPILER}; the Python tests "
                      "will not start under AddressSanitizer")
    endif()
    string(APPEND _python_preload "${_path}:")
  endforeach()
  string(REGEX REPLACE ":$" "" _python_preload "${_python_preload}")
endif()

# pytest through ctest, with the module from the build tree; the rendering tests use the display
# ctest runs under (xvfb-run), as the tools' tests do.
add_test(NAME python.pytest
  COMMAND "${Python3_EXECUTABLE}" -m pytest -q -p no:cacheprovider "${CMAKE_CURRENT_SOURCE_DIR}/tests")
set_tests_properties(python.pytest PROPERTIES
  TIMEOUT 600
  ENVIRONMENT
    "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};PCD_TO_RIBBONS=$<TARGET_FILE:pcd_to_ribbons>;PCL_RIBBONS_TEST_DATA=${PROJECT_SOURCE_DIR}/test/data;PYTHONDONTWRITEBYTECODE=1")
if(_python_preload)
  set_property(TEST python.pytest APPEND PROPERTY ENVIRONMENT "LD_PRELOAD=${_python_preload}")
endif()

# cmake --install puts an importable module below the prefix.
add_test(NAME python.installed_module
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/installed
    -DPYTHON=${Python3_EXECUTABLE}
    -DMODULE_DIR=${PCL_RIBBONS_PYTHON_INSTALL_DIR}
    "-DPRELOAD=${_python_preload}"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/run_installed.cmake)
set_tests_properties(python.installed_module PROPERTIES TIMEOUT 600 RESOURCE_LOCK install_prefix)
