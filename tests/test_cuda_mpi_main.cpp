// GoogleTest main for the CUDA tests that run under mpirun: the runner of every MPI test program
// (mpi_test_runner.hpp) plus two things the GPU tests need: each rank selects its GPU first
// (select_device: ranks of a host spread over its GPUs, several ranks sharing one when there are
// fewer), and when no rank has a usable GPU the program says so and exits with 77, which CTest
// reports as skipped (SKIP_RETURN_CODE in tests/cuda.cmake) instead of passed.
#include <mpi.h>

#include <cstdio>

#include "collectives/cuda/device.hpp"
#include "mpi_test_runner.hpp"

int main(int argc, char** argv) {
  constexpr int kSkipCode = 77;
  bool usable = false;
  numacomp::test::MpiTestHooks hooks;
  hooks.before_tests = [&](int rank, int size) {
    const int device = numacomp::select_device(MPI_COMM_WORLD);
    usable = device >= 0 && numacomp::cuda_usable();
    if (usable && size > 1) std::fprintf(stderr, "[rank %d] using CUDA device %d\n", rank, device);
  };
  hooks.exit_code = [&](int result) {
    int any_gpu = usable ? 1 : 0;
    MPI_Allreduce(MPI_IN_PLACE, &any_gpu, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    if (result != 0 || any_gpu) return result;
    int rank = 0;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    if (rank == 0)
      std::printf("SKIPPED: no usable GPU (%s); the CUDA tests need one\n",
                  numacomp::cuda_unusable_reason().c_str());
    return kSkipCode;
  };
  return numacomp::test::run_mpi_tests(argc, argv, hooks);
}
