// The numacomp command: one executable, one subcommand per file (apps/commands.hpp).
//
// Every rank runs the same command line, so argument errors are the same on every rank and each
// rank can exit on its own; only rank 0 prints. Errors the ranks have agreed on
// (numacomp::CollectiveError, see runtime/error.hpp) are printed once and every rank exits 1 after
// MPI_Finalize. Anything else happened on some ranks only, and the others may be blocked on them,
// so it is printed with its rank and the job is aborted.
#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "apps/commands.hpp"
#include "runtime/error.hpp"

namespace {

using numacomp::apps::Command;

[[noreturn]] void abort_job(int rank, const char* what) {
  std::fprintf(stderr, "numacomp: error [rank %d]: %s\n", rank, what);
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, 1);
  std::_Exit(1);  // MPI_Abort does not return; this documents it for the compiler
}

int run(int argc, char** argv, int rank) {
  CLI::App app{
      "numacomp: collective sort-last image compositing (radix-k, binary swap, direct send) over "
      "MPI.\nRun every command under mpirun; each rank takes part."};
  app.require_subcommand(1);

  // Register each subcommand and remember which CLI::App it added.
  std::vector<std::pair<CLI::App*, Command>> commands;
  auto add = [&](Command (*reg)(CLI::App&)) {
    const std::size_t before = app.get_subcommands([](CLI::App*) { return true; }).size();
    Command cmd = reg(app);
    const auto subs = app.get_subcommands([](CLI::App*) { return true; });
    for (std::size_t i = before; i < subs.size(); ++i) commands.emplace_back(subs[i], cmd);
  };
  add(numacomp::apps::register_composite);
  add(numacomp::apps::register_render);
  add(numacomp::apps::register_bench);
  add(numacomp::apps::register_topo);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Same argv on every rank, hence the same outcome: rank 0 prints (help or the error).
    if (rank == 0) return app.exit(e);
    return e.get_exit_code();
  }

  for (auto& [sub, cmd] : commands)
    if (sub->parsed()) return cmd();
  return 1;  // unreachable: require_subcommand(1) makes parse() throw without one
}

}  // namespace

int main(int argc, char** argv) {
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);

  int code = 1;
  try {
    code = run(argc, argv, rank);
  } catch (const numacomp::CollectiveError& e) {
    if (rank == 0) {
      std::fprintf(stderr, "numacomp: error: %s\n", e.what());
      std::fflush(stderr);
    }
    code = 1;
  } catch (const std::exception& e) {
    abort_job(rank, e.what());
  } catch (...) {
    abort_job(rank, "unknown exception");
  }
  std::fflush(stdout);
  MPI_Finalize();
  return code;
}
