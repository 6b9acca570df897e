# numacomp tests. Two tiers, so most bugs show fast: one-process tests of plans and kernels, and
# the same kind of checks under `mpirun -n P --oversubscribe` for several P, all registered in CTest.
#
# Other parts of the project add their tests in tests/<part>.cmake fragments (included at the end
# of this file) with the two functions below and the libraries numacomp_test_main and test_util.

find_package(GTest REQUIRED)

# Every rank of an oversubscribed job must give up the CPU while it waits in MPI, or 8 ranks on
# 2 cores spin against each other; root needs the two ALLOW variables.
set(NUMACOMP_MPI_TEST_ENV
    "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_mpi_yield_when_idle=1")
set(NUMACOMP_TEST_TIMEOUT 300 CACHE STRING "CTest timeout of each numacomp test, seconds")

# --- the GoogleTest main for MPI programs, and shared helpers --------------------------------------
add_library(numacomp_test_runner STATIC mpi_test_runner.cpp)
target_compile_options(numacomp_test_runner PRIVATE ${NUMACOMP_CXX_FLAGS})
target_include_directories(numacomp_test_runner PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(numacomp_test_runner PUBLIC GTest::gtest MPI::MPI_CXX)
add_library(numacomp_test_main STATIC mpi_main.cpp)
target_compile_options(numacomp_test_main PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(numacomp_test_main PUBLIC numacomp_test_runner)

add_library(test_util STATIC test_util.cpp)
target_compile_options(test_util PRIVATE ${NUMACOMP_CXX_FLAGS})
target_include_directories(test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(test_util PUBLIC numacomp GTest::gtest)

# Common arguments of both registration functions, after the name and the target (or a path to
# an executable that is not a target):
#   ARGS a b ...            arguments of the program
#   LABELS l ...            extra CTest labels
#   ENVIRONMENT V=x ...     extra environment
#   TIMEOUT s               instead of NUMACOMP_TEST_TIMEOUT
#   WORKING_DIRECTORY d
#   FIXTURES_SETUP f / FIXTURES_REQUIRED f
# Either positional, numacomp_add_test(name target ...), or with keywords,
# numacomp_add_test(NAME name TARGET target ...); COMMAND is accepted as a synonym of TARGET.
macro(_numacomp_test_args)
  cmake_parse_arguments(T "" "NAME;TARGET;COMMAND;TIMEOUT;WORKING_DIRECTORY"
                        "RANKS;ARGS;LABELS;ENVIRONMENT;FIXTURES_SETUP;FIXTURES_REQUIRED" ${ARGN})
  if(NOT T_NAME)
    list(POP_FRONT T_UNPARSED_ARGUMENTS T_NAME)
  endif()
  if(T_COMMAND AND NOT T_TARGET)
    set(T_TARGET ${T_COMMAND})
  endif()
  if(NOT T_TARGET)
    list(POP_FRONT T_UNPARSED_ARGUMENTS T_TARGET)
  endif()
  if(NOT T_NAME OR NOT T_TARGET)
    message(FATAL_ERROR "numacomp test registration needs a name and a target")
  endif()
  if(T_UNPARSED_ARGUMENTS)
    message(FATAL_ERROR "numacomp test ${T_NAME}: unexpected arguments ${T_UNPARSED_ARGUMENTS}")
  endif()
  if(TARGET ${T_TARGET})
    set(T_EXE $<TARGET_FILE:${T_TARGET}>)
  else()
    set(T_EXE ${T_TARGET})
  endif()
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT ${NUMACOMP_TEST_TIMEOUT})
  endif()
  if(NOT T_WORKING_DIRECTORY)
    set(T_WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  endif()
endmacro()

function(_numacomp_test_properties test labels env)
  set_tests_properties(${test} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${labels}")
  if(env)
    set_tests_properties(${test} PROPERTIES ENVIRONMENT "${env}")
  endif()
  if(T_FIXTURES_SETUP)
    set_tests_properties(${test} PROPERTIES FIXTURES_SETUP "${T_FIXTURES_SETUP}")
  endif()
  if(T_FIXTURES_REQUIRED)
    set_tests_properties(${test} PROPERTIES FIXTURES_REQUIRED "${T_FIXTURES_REQUIRED}")
  endif()
endfunction()

# A plain one-process test.
function(numacomp_add_test)
  _numacomp_test_args(${ARGN})
  add_test(NAME ${T_NAME} COMMAND ${T_EXE} ${T_ARGS} WORKING_DIRECTORY ${T_WORKING_DIRECTORY})
  set(labels unit ${T_LABELS})
  _numacomp_test_properties(${T_NAME} "${labels}" "${T_ENVIRONMENT}")
endfunction()

# One test per rank count, named <name>.np<P>, run as
#   mpiexec -n P --oversubscribe --bind-to none <program> ARGS...
# RANKS defaults to 1 2 3 4 5 8.
function(numacomp_add_mpi_test)
  _numacomp_test_args(${ARGN})
  if(NOT T_RANKS)
    set(T_RANKS 1 2 3 4 5 8)
  endif()
  foreach(p IN LISTS T_RANKS)
    set(test ${T_NAME}.np${p})
    add_test(NAME ${test}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${p} --oversubscribe
                     --bind-to none ${MPIEXEC_PREFLAGS} ${T_EXE} ${MPIEXEC_POSTFLAGS} ${T_ARGS}
             WORKING_DIRECTORY ${T_WORKING_DIRECTORY})
    set(labels mpi ${T_LABELS})
    set(env ${NUMACOMP_MPI_TEST_ENV} ${T_ENVIRONMENT})
    _numacomp_test_properties(${test} "${labels}" "${env}")
    # Lets `ctest -j N` avoid stacking several oversubscribed jobs on top of each other.
    set_tests_properties(${test} PROPERTIES PROCESSORS ${p})
  endforeach()
endfunction()

# --- this directory's tests ------------------------------------------------------------------------
add_executable(test_plan test_plan.cpp)
target_compile_options(test_plan PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_plan PRIVATE numacomp test_util GTest::gtest_main)
numacomp_add_test(plan test_plan)

add_executable(test_operators test_operators.cpp)
target_compile_options(test_operators PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_operators PRIVATE numacomp test_util GTest::gtest_main)
numacomp_add_test(operators test_operators)

# The vectorised kernels against the scalar ones on every instruction set this CPU runs.
add_executable(test_kernels_simd test_kernels_simd.cpp)
target_compile_options(test_kernels_simd PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_kernels_simd PRIVATE numacomp test_util hwy::hwy GTest::gtest_main)
numacomp_add_test(kernels_simd test_kernels_simd)
# An agreement's reduction, MPI_Allreduce against HostMax (not a test):
# mpirun -n P build/tests/agreement_bench [reductions] [values].
add_executable(agreement_bench agreement_bench.cpp)
target_compile_options(agreement_bench PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(agreement_bench PRIVATE numacomp)

# Their speed, scalar against vectorised (not a test): build/tests/kernels_bench [pixels] [runs].
add_executable(kernels_bench kernels_bench.cpp)
target_compile_options(kernels_bench PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(kernels_bench PRIVATE numacomp test_util)

add_executable(test_half test_half.cpp)
target_compile_options(test_half PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_half PRIVATE numacomp GTest::gtest_main)
numacomp_add_test(half test_half)

add_executable(test_collectives test_collectives.cpp)
target_compile_options(test_collectives PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_collectives PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(collectives test_collectives RANKS 1 2 3 4 5 8)
# The same with the ranks split into two pretend hosts: the shm and auto transports then mix mapped
# memory (inside a host) with messages (across hosts) in one plan.
numacomp_add_mpi_test(collectives.vhosts2 test_collectives RANKS 3 4 8
                      ENVIRONMENT NUMACOMP_VIRTUAL_HOSTS=2)

add_executable(test_errors test_errors.cpp)
target_compile_options(test_errors PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_errors PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(errors test_errors RANKS 1 2 3 4)

# The frame loop: no allocation per frame, and the lent framebuffer equals a copied input.
add_executable(test_frames test_frames.cpp)
target_compile_options(test_frames PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_frames PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(frames test_frames RANKS 1 2 3 4 5 8)

# An install test: `script` (cmake -P) installs numacomp into the build tree and builds the
# consumer project `source` against it, with the extra -D definitions given; runs it. Not in
# sanitizer builds: a consumer is an ordinary program, which cannot link libraries built with a
# sanitizer's instrumentation (the install is what these test, and the plain build tests it).
function(numacomp_add_install_test name source script labels)
  if(NOT NUMACOMP_SANITIZE STREQUAL "")
    return()
  endif()
  # The prefixes this build found its dependencies under (Highway outside the system's paths,
  # say), which a consumer needs as well: as a colon list, since a CMake list would split the
  # argument.
  string(REPLACE ";" ":" prefixes "${CMAKE_PREFIX_PATH}")
  add_test(NAME ${name}
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/${name} -DSOURCE_DIR=${source}
                   -DMPIEXEC=${MPIEXEC_EXECUTABLE} -DDEPENDENCY_PREFIXES=${prefixes} ${ARGN}
                   -P ${script})
  set_tests_properties(${name} PROPERTIES LABELS "${labels}" TIMEOUT ${NUMACOMP_TEST_TIMEOUT}
                       ENVIRONMENT "${NUMACOMP_MPI_TEST_ENV}" PROCESSORS 2)
endfunction()

# --- fragments of the other parts (tests/cli.cmake, tests/topology.cmake, tests/icet.cmake, ...) ----
file(GLOB NUMACOMP_TEST_FRAGMENTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT NUMACOMP_TEST_FRAGMENTS)
foreach(fragment IN LISTS NUMACOMP_TEST_FRAGMENTS)
  include(${fragment})
endforeach()

# Long runs: resident memory, open descriptors and /dev/shm flat over many frames and rebuilt
# compositors.
add_executable(test_longrun test_longrun.cpp)
target_compile_options(test_longrun PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_longrun PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(longrun test_longrun RANKS 1 3 4)
