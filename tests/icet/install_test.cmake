# Builds and runs tests/icet/consumer/hello_icet.c against an installed numacomp, the two ways
# docs/ICET.md describes: CMake find_package(numacomp) + numacomp::icet, and pkg-config
# numacomp-icet with the mpicc wrapper. Run with cmake -P and:
#   BUILD_DIR  numacomp's build directory (installed from)
#   WORK_DIR   scratch directory (prefix, consumer builds)
#   SOURCE_DIR tests/icet/consumer
#   MPIEXEC    mpiexec; MPICC the MPI C compiler wrapper (optional: skips the pkg-config build)
include(${CMAKE_CURRENT_LIST_DIR}/../../cmake/install_test_common.cmake)

# 1. CMake.
run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/cmake-build -DCMAKE_PREFIX_PATH=${prefix}
    -DCMAKE_BUILD_TYPE=Release)
run(${CMAKE_COMMAND} --build ${WORK_DIR}/cmake-build)
run(${MPIEXEC} -n 3 --oversubscribe --bind-to none ${WORK_DIR}/cmake-build/hello_icet)

# 2. pkg-config: mpicc $(pkg-config --cflags numacomp-icet) hello_icet.c $(pkg-config --libs ...)
find_program(PKG_CONFIG pkg-config REQUIRED)
file(GLOB pc_dirs ${prefix}/lib*/pkgconfig ${prefix}/lib/*/pkgconfig)
list(JOIN pc_dirs ":" pc_path)
# Before the caller's own (which may name where numacomp's dependencies' .pc files lie).
if(DEFINED ENV{PKG_CONFIG_PATH} AND NOT "$ENV{PKG_CONFIG_PATH}" STREQUAL "")
  set(pc_path "${pc_path}:$ENV{PKG_CONFIG_PATH}")
endif()
set(ENV{PKG_CONFIG_PATH} "${pc_path}")
execute_process(COMMAND ${PKG_CONFIG} --cflags --libs numacomp-icet RESULT_VARIABLE rc
                OUTPUT_VARIABLE flags ERROR_VARIABLE err OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pkg-config numacomp-icet failed: ${err}")
endif()
separate_arguments(flags UNIX_COMMAND "${flags}")
if(MPICC)
  run(${MPICC} ${SOURCE_DIR}/hello_icet.c -o ${WORK_DIR}/hello_icet_pc ${flags})
  run(${MPIEXEC} -n 2 --oversubscribe --bind-to none ${WORK_DIR}/hello_icet_pc)
endif()
