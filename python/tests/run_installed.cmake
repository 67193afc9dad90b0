# Installs the built project into a scratch prefix and imports the module from there alone (its
# libraries found relative to it). Called by ctest with BUILD_DIR, WORK_DIR, PYTHON, MODULE_DIR
# and PRELOAD (ASan's runtime under a sanitized build, else empty).
file(REMOVE_RECURSE "${WORK_DIR}")
execute_process(COMMAND ${CMAKE_COMMAND} --install "${BUILD_DIR}" --prefix "${WORK_DIR}/prefix"
                RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc}): ${err}")
endif()
set(site "${WORK_DIR}/prefix/${MODULE_DIR}")
set(preload)
if(PRELOAD)
  set(preload "LD_PRELOAD=${PRELOAD}")
endif()
execute_process(
  COMMAND ${CMAKE_COMMAND} -E env "PYTHONPATH=${site}" LD_LIBRARY_PATH= ${preload}
    "${PYTHON}" -c "import numpy as np, pcl_ribbons as pr; print(pr.__file__); p = np.random.default_rng(1).normal(size=(2000, 3)); print(pr.estimate(p / np.linalg.norm(p, axis=1)[:, None]))"
  WORKING_DIRECTORY "${WORK_DIR}" # not the build tree's python/, which holds the built module
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "import from ${site} failed (${rc}): ${err}")
endif()
if(NOT out MATCHES "^${site}/pcl_ribbons")
  message(FATAL_ERROR "the module came from elsewhere than ${site}: ${out}")
endif()
# The libraries it loaded are the prefix's (ldd of the installed module).
file(GLOB module "${site}/pcl_ribbons*.so")
execute_process(COMMAND ldd ${module} OUTPUT_VARIABLE libs)
if(NOT libs MATCHES "${WORK_DIR}/prefix/[^ ]*/libpcl_ribbons\\.so")
  message(FATAL_ERROR "the installed module does not load the prefix's libpcl_ribbons: ${libs}")
endif()
file(REMOVE_RECURSE "${WORK_DIR}")
