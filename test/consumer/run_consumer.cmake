# Installs the built project into a scratch prefix, then configures, builds and runs the consumer
# project against that prefix alone. Called by ctest with BUILD_DIR, SOURCE_DIR, WORK_DIR and KIND
# (render: with the render component; core: the core alone, VTK's config made unfindable).
file(REMOVE_RECURSE "${WORK_DIR}")
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()
run(${CMAKE_COMMAND} --install "${BUILD_DIR}" --prefix "${WORK_DIR}/prefix")
set(extra)
if(KIND STREQUAL "core")
  # No VTK: find_package(VTK) fails, so anything that needs it would fail to configure.
  set(extra -DCMAKE_DISABLE_FIND_PACKAGE_VTK=ON -DVTK_DIR=/nonexistent -DWITH_RENDER=OFF)
else()
  set(extra -DWITH_RENDER=ON)
endif()
if(SANITIZE)
  # Sanitized libraries need a sanitized consumer.
  list(APPEND extra "-DCMAKE_CXX_FLAGS=-fsanitize=${SANITIZE}"
       "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=${SANITIZE}")
endif()
run(${CMAKE_COMMAND} -S "${SOURCE_DIR}" -B "${WORK_DIR}/build"
    -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release ${extra})
run(${CMAKE_COMMAND} --build "${WORK_DIR}/build")
run("${WORK_DIR}/build/consumer")
run("${WORK_DIR}/build/consumer_no_precompile")
if(KIND STREQUAL "core")
  file(READ "${WORK_DIR}/build/CMakeCache.txt" cache)
  if(cache MATCHES "VTK_DIR:PATH=/usr")
    message(FATAL_ERROR "the core-only consumer found VTK")
  endif()
endif()
# Passed: nothing of the run is left (a failed run keeps its prefix and build for a look).
file(REMOVE_RECURSE "${WORK_DIR}")
