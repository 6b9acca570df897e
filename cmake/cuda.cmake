include_guard(GLOBAL)

# CUDA parts of numacomp: GPU compositing kernels, the device engine and the CUDA IPC transport in
# the core library, and the GPU benchmark in a library of its own. Included by the root
# CMakeLists.txt when NUMACOMP_HAVE_CUDA is on (nvcc found). Everything here compiles and links
# without a GPU; at run time cuda_usable() decides, and the tests skip with a visible message when
# it is false.

# sm_90 machine code for the H100/H200 this is measured on, plus compute_75 PTX that the driver
# compiles at load time for any other GPU CUDA 13 supports. Override with
# -DNUMACOMP_CUDA_ARCHITECTURES=... (CMake's CUDA_ARCHITECTURES syntax).
set(NUMACOMP_CUDA_ARCHITECTURES "90-real;75-virtual"
    CACHE STRING "CUDA architectures for numacomp's kernels")

target_sources(numacomp PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/cuda_check.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/cuda/blend_kernels.cu
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/cuda/device.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/cuda/device_backend.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../transport/cuda_ipc.cpp
)

# The GPU benchmark behind `numacomp bench --device gpu`, for the command and the tests that drive
# it. Static and neither installed nor exported: applications of the installed library do not
# carry benchmark code (the root CMakeLists.txt leaves its headers out of the install too).
add_library(numacomp_bench STATIC
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/cuda/device_bench.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/cuda/bench_kernels.cu
)
target_compile_options(numacomp_bench PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${NUMACOMP_CXX_FLAGS}>)
target_link_libraries(numacomp_bench PUBLIC numacomp)
target_link_libraries(numacomp_cli PRIVATE numacomp_bench)

# The demo renderer's CUDA kernel (`numacomp render --device gpu`), for the command only.
add_library(numacomp_render_gpu STATIC ${CMAKE_CURRENT_LIST_DIR}/../apps/render_gpu.cu)
target_link_libraries(numacomp_render_gpu PUBLIC numacomp)
target_link_libraries(numacomp_cli PRIVATE numacomp_render_gpu)

# C++20, as the rest of the project (the shared headers need it). CMake before 3.27 does not know
# nvcc's C++20 flag; tell it.
if(NOT CMAKE_CUDA20_STANDARD_COMPILE_OPTION)
  set(CMAKE_CUDA20_STANDARD_COMPILE_OPTION "-std=c++20")
  set(CMAKE_CUDA20_EXTENSION_COMPILE_OPTION "-std=c++20")
endif()
foreach(target numacomp numacomp_bench numacomp_render_gpu)
  set_target_properties(${target} PROPERTIES
    CUDA_ARCHITECTURES "${NUMACOMP_CUDA_ARCHITECTURES}"
    CUDA_STANDARD 20
    CUDA_STANDARD_REQUIRED ON
    CUDA_SEPARABLE_COMPILATION OFF)
  # Bit-exactness with the CPU operators: no FMA contraction, IEEE denormals, IEEE division (the
  # host side is built with -ffp-contract=off). -Xcompiler passes the host compiler's warning flags.
  target_compile_options(${target} PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:-fmad=false -ftz=false -prec-div=true -prec-sqrt=true
                                -Xcompiler=-ffp-contract=off -Xcompiler=-Wall
                                -Xcompiler=-Wno-unknown-pragmas>)
endforeach()
target_compile_definitions(numacomp PUBLIC NUMACOMP_HAVE_CUDA=1)
# The public headers of the CUDA parts need no CUDA headers, but the library's objects need the
# runtime: consumers of an installed numacomp therefore need find_dependency(CUDAToolkit).
target_link_libraries(numacomp PUBLIC CUDA::cudart)

# How ranks sharing a GPU order their stages: host counters against stream-ordered signals
# (transport/cuda_signal_bench.cu). A measuring program for GPU machines; not installed.
add_executable(cuda_signal_bench ${CMAKE_CURRENT_LIST_DIR}/../transport/cuda_signal_bench.cu)
target_link_libraries(cuda_signal_bench PRIVATE MPI::MPI_CXX CUDA::cudart CUDA::cuda_driver)
set_target_properties(cuda_signal_bench PROPERTIES
  CUDA_ARCHITECTURES "${NUMACOMP_CUDA_ARCHITECTURES}"
  CUDA_STANDARD 20
  CUDA_STANDARD_REQUIRED ON)
