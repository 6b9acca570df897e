// GoogleTest main for the CUDA tests that run under mpirun. Like tests/mpi_main.cpp (every rank
// runs every test, failures are printed with their rank, the exit code is the maximum over ranks),
// plus two things the GPU tests need: each rank selects its GPU first (select_device: ranks of a
// host spread over its GPUs, several ranks sharing one when there are fewer), and when no rank has
// a usable GPU the program says so and exits with 77, which CTest reports as skipped
// (SKIP_RETURN_CODE in tests/cuda.cmake) instead of passed.
#include <execinfo.h>
#include <gtest/gtest.h>
#include <mpi.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>

#include "collectives/cuda/device.hpp"

namespace {

constexpr int kSkipCode = 77;

class RankFailurePrinter : public testing::EmptyTestEventListener {
 public:
  explicit RankFailurePrinter(int rank) : rank_(rank) {}

  void OnTestPartResult(const testing::TestPartResult& r) override {
    if (!r.failed()) return;
    const testing::TestInfo* info = testing::UnitTest::GetInstance()->current_test_info();
    std::fprintf(stderr, "[rank %d] %s:%d: %s%s%s\n%s\n", rank_,
                 r.file_name() ? r.file_name() : "unknown file", r.line_number(),
                 info ? info->test_suite_name() : "", info ? "." : "", info ? info->name() : "",
                 r.message());
    std::fflush(stderr);
  }

 private:
  int rank_;
};

// SIGUSR1 prints this rank's stack to stderr and lets the program go on: scripts/gpu-check sends it
// to the ranks of a test that has run past its limit, before killing them, to show where each one
// waits. backtrace() is called once at start-up, so the handler does not load libgcc in a signal.
int g_rank = -1;
extern "C" void print_stack(int) {
  char head[64];
  const int n = std::snprintf(head, sizeof head, "[rank %d] stack at SIGUSR1:\n", g_rank);
  if (n > 0 && write(STDERR_FILENO, head, static_cast<std::size_t>(n)) < 0) return;
  void* frames[64];
  backtrace_symbols_fd(frames, backtrace(frames, 64), STDERR_FILENO);
}

}  // namespace

int main(int argc, char** argv) {
  // Line-buffered, so a run killed at its time limit still shows how far it got.
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  MPI_Init(&argc, &argv);
  testing::InitGoogleTest(&argc, argv);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  g_rank = rank;
  void* warm[1];
  backtrace(warm, 1);
  std::signal(SIGUSR1, print_stack);
  const int device = numacomp::select_device(MPI_COMM_WORLD);
  const bool usable = device >= 0 && numacomp::cuda_usable();
  if (usable && size > 1) std::fprintf(stderr, "[rank %d] using CUDA device %d\n", rank, device);

  testing::TestEventListeners& listeners = testing::UnitTest::GetInstance()->listeners();
  if (rank != 0) delete listeners.Release(listeners.default_result_printer());
  if (rank != 0 || size > 1) listeners.Append(new RankFailurePrinter(rank));

  const int local = RUN_ALL_TESTS();
  int global = local;
  MPI_Allreduce(&local, &global, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  int any_gpu = usable ? 1 : 0;
  MPI_Allreduce(MPI_IN_PLACE, &any_gpu, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (rank == 0 && global != local)
    std::fprintf(stderr, "[rank 0] tests failed on another rank (see the [rank N] lines)\n");
  if (global == 0 && !any_gpu) {
    if (rank == 0)
      std::printf("SKIPPED: no usable GPU (%s); the CUDA tests need one\n",
                  numacomp::cuda_unusable_reason().c_str());
    global = kSkipCode;
  }
  MPI_Finalize();
  return global;
}
