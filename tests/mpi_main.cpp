// GoogleTest main for MPI test programs. Every rank runs every test; rank 0 prints the usual
// report, and every rank prints each failed assertion it sees prefixed with "[rank N]", so a
// failure that happens only on rank 3 is still reported (and attributed). The exit code is the
// maximum over ranks, so mpirun, and CTest, see a failure on any rank as a failure of the job.
//
// Tests that call collectives must do so unconditionally (EXPECT_*, not an ASSERT_* that returns
// early on some ranks before a collective), or the ranks fall out of step.
#include <gtest/gtest.h>
#include <mpi.h>

#include <cstdio>
#include <string>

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

}  // namespace

int main(int argc, char** argv) {
  // Line-buffered, so a run killed at its time limit still shows how far it got.
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  MPI_Init(&argc, &argv);
  testing::InitGoogleTest(&argc, argv);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);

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
  MPI_Finalize();
  return global;
}
