// The reduction of a frame's agreement, MPI_Allreduce against HostMax (transport/progress.hpp),
// among the ranks of one host:
//   mpirun -n P build/tests/agreement_bench [reductions (default 2000)] [values (default 5)]
// Runs the reductions back to back, each way in turn three times, and prints on rank 0 the
// median time of one reduction each way in microseconds and their ratio. Not a test: the numbers
// are what docs/RESULTS.md quotes for the agreements through shared memory.
#include <mpi.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "transport/progress.hpp"

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const int n = argc > 1 ? std::max(1, std::atoi(argv[1])) : 2000;
  const int values = argc > 2 ? std::max(1, std::atoi(argv[2])) : 5;
  std::unique_ptr<numacomp::HostMax> hm =
      numacomp::HostMax::create(MPI_COMM_WORLD, 1, static_cast<std::size_t>(values));
  if (!hm) {
    if (rank == 0)
      std::printf("agreement_bench: needs 2 or more ranks on one host (%d rank(s) here)\n", size);
    MPI_Finalize();
    return size < 2 ? 0 : 1;
  }
  std::vector<int> v(static_cast<std::size_t>(values));
  std::vector<double> mpi_us, host_us;
  for (int run = 0; run < 6; ++run) {
    const bool host = run % 2 == 1;
    MPI_Barrier(MPI_COMM_WORLD);
    const double t0 = MPI_Wtime();
    for (int i = 0; i < n; ++i) {
      std::fill(v.begin(), v.end(), rank + i);
      if (host)
        hm->max(v);
      else
        MPI_Allreduce(MPI_IN_PLACE, v.data(), values, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    }
    double us = (MPI_Wtime() - t0) / n * 1e6;
    MPI_Allreduce(MPI_IN_PLACE, &us, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    (host ? host_us : mpi_us).push_back(us);
    if (v[0] != size - 1 + n - 1) {  // the last reduction's maximum: the highest rank's value
      std::fprintf(stderr, "agreement_bench: rank %d got %d, expected %d\n", rank, v[0],
                   size - 1 + n - 1);
      MPI_Abort(MPI_COMM_WORLD, 1);
    }
  }
  auto median = [](std::vector<double> x) {
    std::sort(x.begin(), x.end());
    return x[x.size() / 2];
  };
  if (rank == 0)
    std::printf(
        "agreement_bench: %d ranks, %d values: MPI_Allreduce %.1f us, HostMax %.1f us, "
        "ratio %.3f (medians of 3 runs of %d)\n",
        size, values, median(mpi_us), median(host_us), median(host_us) / median(mpi_us), n);
  hm.reset();
  MPI_Finalize();
  return 0;
}
