# CUDA tests. They build wherever nvcc is found (CI: a compile and link check) and, without
# a usable GPU, every test prints why it skips and exits with 77, which CTest reports as skipped.
# scripts/gpu-check builds and runs them on a GPU machine.
if(NOT NUMACOMP_HAVE_CUDA)
  return()
endif()

set(NUMACOMP_CUDA_SKIP_CODE 77)

# Kernels against the CPU operators, one process: on the GPU (skipped without one), and the same
# kernel bodies emulated on the host, which runs everywhere (CI included).
add_executable(test_cuda_kernels test_cuda_kernels.cpp)
target_compile_options(test_cuda_kernels PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_cuda_kernels PRIVATE numacomp test_util GTest::gtest CUDA::cudart)
numacomp_add_test(cuda_kernels test_cuda_kernels LABELS cuda
                  ARGS --gtest_filter=CudaKernels.*:*/gpu*)
set_tests_properties(cuda_kernels PROPERTIES SKIP_RETURN_CODE ${NUMACOMP_CUDA_SKIP_CODE})
numacomp_add_test(cuda_kernels_emulated test_cuda_kernels LABELS cuda
                  ARGS --gtest_filter=*/emulated*)

# The one-pass kernel, emulated on the host, against the CPU Compositor (runs everywhere).
add_executable(test_one_pass test_one_pass.cpp)
target_compile_options(test_one_pass PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_one_pass PRIVATE numacomp test_util numacomp_test_main CUDA::cudart)
numacomp_add_mpi_test(one_pass test_one_pass RANKS 1 2 3 4 5 8)

# The demo renderer's CUDA kernel against the CPU renderer (one process; skipped without a GPU).
add_executable(test_cuda_render test_cuda_render.cpp ${PROJECT_SOURCE_DIR}/apps/scene.cpp)
target_compile_options(test_cuda_render PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_cuda_render PRIVATE numacomp_render_gpu GTest::gtest)
numacomp_add_test(cuda_render test_cuda_render LABELS cuda)
set_tests_properties(cuda_render PROPERTIES SKIP_RETURN_CODE ${NUMACOMP_CUDA_SKIP_CODE})

# The device engine against the CPU Compositor and the reference, several ranks sharing the GPU.
set(_cuda_ranks 1 2 3 4)
add_executable(test_cuda_engine test_cuda_engine.cpp test_cuda_mpi_main.cpp)
target_compile_options(test_cuda_engine PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_cuda_engine PRIVATE numacomp numacomp_bench test_util numacomp_test_runner
                                               CUDA::cudart)
# Exported symbols name the frames of the stacks printed on SIGUSR1 (mpi_test_runner.hpp).
set_target_properties(test_cuda_engine PROPERTIES ENABLE_EXPORTS ON)
numacomp_add_mpi_test(cuda_engine test_cuda_engine RANKS ${_cuda_ranks} LABELS cuda)

# The GPU benchmark driver, small, as a smoke test (scripts/gpu-check runs it at full size).
add_executable(test_cuda_bench test_cuda_bench.cpp)
target_compile_options(test_cuda_bench PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_cuda_bench PRIVATE numacomp numacomp_bench)
numacomp_add_mpi_test(cuda_bench test_cuda_bench RANKS 4 LABELS cuda
                      ARGS --width 256 --height 128 --frames 2 --warmup 1)

foreach(p IN LISTS _cuda_ranks)
  set_tests_properties(cuda_engine.np${p} PROPERTIES SKIP_RETURN_CODE ${NUMACOMP_CUDA_SKIP_CODE})
endforeach()
set_tests_properties(cuda_bench.np4 PROPERTIES SKIP_RETURN_CODE ${NUMACOMP_CUDA_SKIP_CODE})
