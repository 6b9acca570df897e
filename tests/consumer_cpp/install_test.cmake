# Builds and runs tests/consumer_cpp/project (docs/API.md's C++ API example) against an installed
# numacomp with CMake's find_package(numacomp) and numacomp::numacomp, at the compiler's default
# C++ standard: the exported target must carry numacomp's own. Run with cmake -P and:
#   BUILD_DIR  numacomp's build directory (installed from)
#   WORK_DIR   scratch directory (prefix, consumer build)
#   SOURCE_DIR tests/consumer_cpp/project
#   MPIEXEC    mpiexec; CXX the C++ compiler numacomp was built with (optional)
include(${CMAKE_CURRENT_LIST_DIR}/../../cmake/install_test_common.cmake)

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
