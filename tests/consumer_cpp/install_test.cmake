# Builds and runs tests/consumer_cpp/project (README.md's C++ API example) against an installed
# numacomp with CMake's find_package(numacomp) and numacomp::numacomp, at the compiler's default
# C++ standard: the exported target must carry numacomp's own. Run with cmake -P and:
#   BUILD_DIR  numacomp's build directory (installed from)
#   WORK_DIR   scratch directory (prefix, consumer build)
#   SOURCE_DIR tests/consumer_cpp/project
#   MPIEXEC    mpiexec; CXX the C++ compiler numacomp was built with (optional)
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " cmd "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${cmd}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()

set(prefix ${WORK_DIR}/prefix)
file(REMOVE_RECURSE ${WORK_DIR})
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})

set(compiler "")
if(CXX)
  set(compiler -DCMAKE_CXX_COMPILER=${CXX})
endif()
run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/build -DCMAKE_PREFIX_PATH=${prefix}
    -DCMAKE_BUILD_TYPE=Release ${compiler})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
# One rank, two, and eight (the README's radixk:4,2).
foreach(n 1 2 8)
  run(${MPIEXEC} -n ${n} --oversubscribe --bind-to none ${WORK_DIR}/build/hello_numacomp)
endforeach()
