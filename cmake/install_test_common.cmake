# The start every install test script shares (cmake -P, with BUILD_DIR and WORK_DIR set): run(),
# which fails the test with the command's output, and a fresh install of numacomp's build into
# ${prefix} (= WORK_DIR/prefix). DEPENDENCY_PREFIXES (optional, colon-separated): where numacomp's
# build found dependencies outside the system's paths; the consumers' find_package searches them
# too (CMake reads the CMAKE_PREFIX_PATH environment variable besides its own variable), as would
# a user's own CMAKE_PREFIX_PATH.
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " cmd "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${cmd}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()

set(prefix ${WORK_DIR}/prefix)
if(DEPENDENCY_PREFIXES)
  set(ENV{CMAKE_PREFIX_PATH} "${DEPENDENCY_PREFIXES}")
endif()
file(REMOVE_RECURSE ${WORK_DIR})
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})
