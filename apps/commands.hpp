// Each subcommand of the numacomp command lives in its own file and registers itself here.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>

namespace numacomp::apps {

// register_X adds subcommand X to `app` and returns the function main() runs when it is chosen;
// that function returns the process exit code. main() owns MPI_Init/MPI_Finalize and turns
// numacomp::Error into a message on stderr (once per rank) and exit code 1.
using Command = std::function<int()>;

Command register_composite(CLI::App& app);  // apps/composite.cpp
Command register_render(CLI::App& app);     // apps/render.cpp  (the demo renderer)
Command register_bench(CLI::App& app);      // apps/bench.cpp
Command register_topo(CLI::App& app);       // apps/topo.cpp   (the machine's topology)

}  // namespace numacomp::apps
