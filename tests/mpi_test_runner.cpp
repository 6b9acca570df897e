#include "mpi_test_runner.hpp"

#include <execinfo.h>
#include <gtest/gtest.h>
#include <mpi.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <string>

namespace numacomp::test {

namespace {

class RankFailurePrinter : public testing::EmptyTestEventListener {
 public:
  explicit RankFailurePrinter(int rank) : rank_(rank) {}

  // The test's name is remembered here: UnitTest::current_test_info() takes the lock that
  // gtest already holds while it reports a part result, so calling it below would deadlock.
  void OnTestStart(const testing::TestInfo& info) override {
    test_ = std::string(info.test_suite_name()) + "." + info.name();
  }
  void OnTestEnd(const testing::TestInfo&) override { test_.clear(); }

  void OnTestPartResult(const testing::TestPartResult& r) override {
    if (!r.failed()) return;
    std::fprintf(stderr, "[rank %d] %s:%d: %s\n%s\n", rank_,
                 r.file_name() ? r.file_name() : "unknown file", r.line_number(),
                 test_.empty() ? "(outside a test)" : test_.c_str(), r.message());
    std::fflush(stderr);
  }

 private:
  int rank_;
  std::string test_;
};

// SIGUSR1: this rank's stack to stderr. backtrace() runs once before the handler is installed, so
// the handler does not load libgcc inside a signal.
int g_rank = -1;
extern "C" void print_stack(int) {
  char head[64];
  const int n = std::snprintf(head, sizeof head, "[rank %d] stack at SIGUSR1:\n", g_rank);
  if (n > 0 && write(STDERR_FILENO, head, static_cast<std::size_t>(n)) < 0) return;
  void* frames[64];
  backtrace_symbols_fd(frames, backtrace(frames, 64), STDERR_FILENO);
}

}  // namespace

int run_mpi_tests(int argc, char** argv, const MpiTestHooks& hooks) {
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
  if (hooks.before_tests) hooks.before_tests(rank, size);

  testing::TestEventListeners& listeners = testing::UnitTest::GetInstance()->listeners();
  if (rank != 0) delete listeners.Release(listeners.default_result_printer());
  // Rank 0's default printer already shows its failures, but without the rank; with several
  // ranks the prefixed line makes every rank's failures look alike.
  if (rank != 0 || size > 1) listeners.Append(new RankFailurePrinter(rank));

  const int local = RUN_ALL_TESTS();
  int global = local;
  MPI_Allreduce(&local, &global, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (rank == 0 && global != local)
    std::fprintf(stderr, "[rank 0] tests failed on another rank (see the [rank N] lines)\n");
  if (hooks.exit_code) global = hooks.exit_code(global);
  MPI_Finalize();
  return global;
}

}  // namespace numacomp::test
