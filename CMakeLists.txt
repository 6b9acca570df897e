cmake_minimum_required(VERSION 3.20)
project(numacomp VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(NUMACOMP_BUILD_TESTS "Build the tests" ON)
option(NUMACOMP_WITH_CUDA "Build CUDA transports and kernels when nvcc is found" ON)
# Reliability builds (docs/RELIABILITY.md). NUMACOMP_SANITIZE=address builds everything with
# AddressSanitizer and UndefinedBehaviorSanitizer, =thread with ThreadSanitizer; NUMACOMP_FUZZ adds
# the libFuzzer targets of tests/fuzz (needs clang). scripts/test --sanitize and scripts/fuzz set
# them in build directories of their own.
set(NUMACOMP_SANITIZE "" CACHE STRING "Sanitizers for every target: '', address or thread")
set_property(CACHE NUMACOMP_SANITIZE PROPERTY STRINGS "" address thread)
option(NUMACOMP_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)
if(NUMACOMP_SANITIZE STREQUAL "address")
  # Recoverable checks are made fatal so a test fails at the first report instead of printing it
  # and passing; frame pointers give whole stacks in the reports.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(NUMACOMP_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
elseif(NOT NUMACOMP_SANITIZE STREQUAL "")
  message(FATAL_ERROR "NUMACOMP_SANITIZE must be empty, address or thread, not ${NUMACOMP_SANITIZE}")
endif()
if(NUMACOMP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "NUMACOMP_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
  endif()
  # Every library gets the coverage instrumentation the fuzzer steers by and the address and
  # undefined-behaviour checks that turn a bad access into a finding; the targets themselves link
  # the fuzzer's main (tests/fuzz/CMakeLists.txt).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# --- dependencies -----------------------------------------------------------------------------
find_package(MPI REQUIRED COMPONENTS CXX)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HWLOC REQUIRED IMPORTED_TARGET hwloc)
find_package(Threads REQUIRED)
# Google Highway: the vectorised kernels (runtime/kernels_simd.cpp), compiled for every instruction
# set it targets and chosen at run time.
find_package(hwy REQUIRED)
# Threads inside a rank (the compositor splits large loads, blends and gathers); GCC's libgomp.
find_package(OpenMP REQUIRED COMPONENTS CXX)

# Imath's half. Debian and most distributions ship it (with OpenEXR 3). Where only the headers are
# available (the GPU machine carries them), use them without the library's lookup table.
find_package(Imath CONFIG QUIET)
if(Imath_FOUND)
  set(NUMACOMP_IMATH_TARGET Imath::Imath)
  message(STATUS "numacomp: Imath ${Imath_VERSION}")
else()
  find_path(NUMACOMP_IMATH_INCLUDE Imath/half.h HINTS ${CMAKE_SOURCE_DIR}/carry/include)
  if(NOT NUMACOMP_IMATH_INCLUDE)
    message(FATAL_ERROR "numacomp needs Imath (Debian: libimath-dev)")
  endif()
  add_library(numacomp_imath INTERFACE)
  target_include_directories(numacomp_imath INTERFACE $<BUILD_INTERFACE:${NUMACOMP_IMATH_INCLUDE}>)
  target_compile_definitions(numacomp_imath INTERFACE IMATH_HALF_NO_LOOKUP_TABLE)
  set(NUMACOMP_IMATH_TARGET numacomp_imath)
  message(STATUS "numacomp: Imath headers only, from ${NUMACOMP_IMATH_INCLUDE}")
endif()

find_package(OpenEXR 3 CONFIG QUIET)
if(OpenEXR_FOUND)
  message(STATUS "numacomp: OpenEXR ${OpenEXR_VERSION}: EXR input and output enabled")
else()
  message(STATUS "numacomp: OpenEXR not found: EXR input and output disabled "
                 "(numacomp composite and render will say so)")
endif()

find_package(PNG QUIET)
find_package(CLI11 CONFIG QUIET)
find_package(nlohmann_json 3 QUIET)
foreach(hdr CLI/CLI.hpp nlohmann/json.hpp)
  string(MAKE_C_IDENTIFIER ${hdr} var)
  find_path(NUMACOMP_INC_${var} ${hdr} HINTS ${CMAKE_SOURCE_DIR}/carry/include)
  if(NOT NUMACOMP_INC_${var})
    message(FATAL_ERROR "numacomp needs ${hdr} (Debian: libcli11-dev, nlohmann-json3-dev)")
  endif()
endforeach()

set(NUMACOMP_HAVE_CUDA OFF)
if(NUMACOMP_WITH_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    set(NUMACOMP_HAVE_CUDA ON)
    message(STATUS "numacomp: CUDA ${CMAKE_CUDA_COMPILER_VERSION}: GPU paths enabled")
  else()
    message(STATUS "numacomp: no nvcc: GPU paths disabled")
  endif()
endif()

# Every rank, strategy and device must round the same operations the same way: no FMA contraction.
set(NUMACOMP_CXX_FLAGS -ffp-contract=off -Wall -Wextra -Wno-unused-parameter)

# --- the library --------------------------------------------------------------------------------
add_library(numacomp
  runtime/error.cpp
  runtime/image.cpp
  runtime/half.cpp
  runtime/hosts.cpp
  runtime/operators.cpp
  runtime/kernels_simd.cpp
  runtime/reference.cpp
  collectives/plan.cpp
  collectives/compositor.cpp
  collectives/host_backend.cpp
  collectives/bound.cpp
  transport/mpi_transport.cpp
  transport/shm_transport.cpp
  transport/progress.cpp
  runtime/config.cpp
  runtime/sanitize.cpp
  runtime/metrics.cpp
  runtime/resources.cpp
  runtime/watchdog.cpp
)
add_library(numacomp::numacomp ALIAS numacomp)
# The headers need C++20 (std::span, defaulted comparisons): consumers get it with the target, and
# numacomp::io with its link to it. numacomp::icet's headers are C.
target_compile_features(numacomp PUBLIC cxx_std_20)
target_compile_options(numacomp PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${NUMACOMP_CXX_FLAGS}>)
target_include_directories(numacomp PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/numacomp>)
# Only the MPI C API is used; Open MPI's deprecated C++ bindings would only add warnings.
target_compile_definitions(numacomp PUBLIC OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
target_link_libraries(numacomp PRIVATE hwy::hwy OpenMP::OpenMP_CXX)
target_link_libraries(numacomp PUBLIC MPI::MPI_CXX PkgConfig::HWLOC Threads::Threads
                                      $<BUILD_INTERFACE:${NUMACOMP_IMATH_TARGET}>)
if(Imath_FOUND)
  target_link_libraries(numacomp PUBLIC $<INSTALL_INTERFACE:Imath::Imath>)
endif()

# Image files (EXR via OpenEXR, PNG via libpng) are a separate library so the core has no
# dependency on them.
add_library(numacomp_io runtime/image_io.cpp)
add_library(numacomp::io ALIAS numacomp_io)
set_target_properties(numacomp_io PROPERTIES EXPORT_NAME io)
target_compile_options(numacomp_io PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(numacomp_io PUBLIC numacomp)
if(OpenEXR_FOUND)
  target_link_libraries(numacomp_io PRIVATE OpenEXR::OpenEXR)
  target_compile_definitions(numacomp_io PUBLIC NUMACOMP_HAVE_OPENEXR=1)
endif()
if(PNG_FOUND)
  target_link_libraries(numacomp_io PRIVATE PNG::PNG)
  target_compile_definitions(numacomp_io PUBLIC NUMACOMP_HAVE_PNG=1)
endif()

# --- the numacomp command -------------------------------------------------------------------------
add_executable(numacomp_cli
  apps/main.cpp
  apps/composite.cpp
  apps/render.cpp
  apps/scene.cpp
  apps/bench.cpp
)
set_target_properties(numacomp_cli PROPERTIES OUTPUT_NAME numacomp)
# `numacomp bench --accuracy` as a library, so the command and the tests share one build of it.
add_library(numacomp_accuracy STATIC apps/accuracy.cpp apps/accuracy_plot.cpp apps/accuracy_scenes.cpp)
target_compile_options(numacomp_accuracy PRIVATE ${NUMACOMP_CXX_FLAGS})
target_include_directories(numacomp_accuracy PUBLIC ${NUMACOMP_INC_CLI_CLI_hpp}
                                                    ${NUMACOMP_INC_nlohmann_json_hpp})
target_link_libraries(numacomp_accuracy PUBLIC numacomp numacomp_io)
target_compile_options(numacomp_cli PRIVATE ${NUMACOMP_CXX_FLAGS})
target_include_directories(numacomp_cli PRIVATE ${NUMACOMP_INC_CLI_CLI_hpp}
                                                ${NUMACOMP_INC_nlohmann_json_hpp})
target_link_libraries(numacomp_cli PRIVATE numacomp numacomp_io numacomp_accuracy)

# Optional parts, each owned by its own CMake file.
include(cmake/topology.cmake OPTIONAL)
include(cmake/sparse.cmake OPTIONAL)
if(NUMACOMP_HAVE_CUDA)
  include(cmake/cuda.cmake OPTIONAL)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/icet/CMakeLists.txt)
  add_subdirectory(icet)
endif()

# --- install and package config ---------------------------------------------------------------------
install(TARGETS numacomp numacomp_io EXPORT numacompTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/numacomp)
install(TARGETS numacomp_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# The GPU benchmark's headers stay out: its code is not in the installed library (cmake/cuda.cmake).
foreach(dir runtime collectives transport)
  install(DIRECTORY ${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/numacomp/${dir}
          FILES_MATCHING PATTERN "*.hpp"
          PATTERN "device_bench.hpp" EXCLUDE PATTERN "bench_kernels.hpp" EXCLUDE)
endforeach()
install(FILES numacomp.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/numacomp)
install(EXPORT numacompTargets NAMESPACE numacomp:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/numacomp)
# Which optional packages the build used, as booleans for the package config (a package that was
# not looked for, or not found, may leave its _FOUND variable empty, and `if()` of nothing is
# false but `if(NOT)` of nothing is false too).
foreach(pkg Imath OpenEXR PNG)
  if(${pkg}_FOUND)
    set(NUMACOMP_CONFIG_${pkg} TRUE)
  else()
    set(NUMACOMP_CONFIG_${pkg} FALSE)
  endif()
endforeach()
configure_package_config_file(cmake/numacompConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/numacompConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/numacomp)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/numacompConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/numacompConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/numacompConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/numacomp)

# --- tests -------------------------------------------------------------------------------------------
if(NUMACOMP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(NUMACOMP_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
