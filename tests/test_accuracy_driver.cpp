// A standalone driver of the accuracy bench, with the options of `numacomp bench --accuracy`:
//   mpirun -n 4 build/tests/accuracy_bench --width 512 --height 512 --json acc.json --plot acc.png
// Errors agreed by every rank are printed once and exit 1, as numacomp's own main does.
#include <mpi.h>

#include <cstdio>
#include <exception>

#include <CLI/CLI.hpp>

#include "apps/accuracy.hpp"
#include "runtime/error.hpp"

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  int code = 0;
  numacomp::apps::AccuracyOptions o;
  CLI::App app{"numacomp accuracy bench: time, bytes and error of every precision choice"};
  numacomp::apps::add_accuracy_options(&app, o, true);
  try {
    app.parse(argc, argv);
    code = numacomp::apps::run_accuracy_bench(MPI_COMM_WORLD, o);
  } catch (const CLI::ParseError& e) {
    code = rank == 0 ? app.exit(e) : e.get_exit_code();
  } catch (const numacomp::CollectiveError& e) {
    if (rank == 0) std::fprintf(stderr, "accuracy_bench: error: %s\n", e.what());
    code = 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "accuracy_bench: error [rank %d]: %s\n", rank, e.what());
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Finalize();
  return code;
}
