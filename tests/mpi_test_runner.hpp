// The GoogleTest runner of every MPI test program (tests/mpi_main.cpp is the usual main; the CUDA
// tests have their own, tests/test_cuda_mpi_main.cpp, around the same runner). Every rank runs
// every test; rank 0 prints the usual report, and every rank prints each failed assertion it sees
// prefixed with "[rank N]", so a failure that happens only on rank 3 is still reported (and
// attributed). The exit code is the maximum over ranks, so mpirun, and CTest, see a failure on any
// rank as a failure of the job. stdout is line-buffered, so a run killed at its time limit still
// shows how far it got, and SIGUSR1 makes a rank print its stack to stderr and go on (how
// scripts/gpu-check shows where the ranks of a hung test wait).
//
// Tests that call collectives must do so unconditionally (EXPECT_*, not an ASSERT_* that returns
// early on some ranks before a collective), or the ranks fall out of step.
#pragma once

#include <functional>

namespace numacomp::test {

struct MpiTestHooks {
  // After MPI_Init and InitGoogleTest, before the tests (rank and size of MPI_COMM_WORLD).
  std::function<void(int rank, int size)> before_tests;
  // After the tests: maps the result combined over ranks to the exit code (collective: every
  // rank calls it, before MPI_Finalize).
  std::function<int(int result)> exit_code;
};

int run_mpi_tests(int argc, char** argv, const MpiTestHooks& hooks = {});

}  // namespace numacomp::test
