// A small driver for run_device_bench (collectives/cuda/device_bench.hpp) until `numacomp bench
// --device gpu` calls it: scripts/gpu-check runs it at 4 ranks sharing one GPU on 4096x4096
// rgba8+depth, and CTest runs it small as a smoke test (exit code 77, skipped, without a GPU).
//
//   mpirun -n 4 test_cuda_bench [--width W] [--height H] [--precision rgba8|rgba16f|rgba32f]
//       [--mode z|over|depth] [--strategy auto|bswap|direct|radixk:...] [--frames N] [--warmup N]
//       [--active F] [--rects] [--sparse] [--markdown FILE] [--quick]
//
// --rects puts the active pixels in four rectangles a rank (else at random); --sparse composites
// with the sparse encoding (tile activity). --quick times only the default path (CUDA IPC,
// read-and-blend), the same with the input drawn into the lent framebuffer, and the host-staged
// path. Exit code 1 when any path's result differs from the CPU Compositor's.
#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "collectives/cuda/device.hpp"
#include "collectives/cuda/device_bench.hpp"
#include "runtime/error.hpp"

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  int rc = 0;
  try {
    numacomp::DeviceBenchOptions o;
    std::string markdown;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw numacomp::Error("option " + a + " needs a value");
        return argv[++i];
      };
      if (a == "--width")
        o.width = std::stoll(value());
      else if (a == "--height")
        o.height = std::stoll(value());
      else if (a == "--precision")
        o.precision = numacomp::parse_color_format(value());
      else if (a == "--mode")
        o.mode = numacomp::parse_mode(value());
      else if (a == "--strategy")
        o.strategy = numacomp::Strategy::parse(value());
      else if (a == "--frames")
        o.frames = std::stoi(value());
      else if (a == "--warmup")
        o.warmup = std::stoi(value());
      else if (a == "--active")
        o.active = std::stod(value());
      else if (a == "--rects")
        o.rects = true;
      else if (a == "--sparse")
        o.sparse = true;
      else if (a == "--markdown")
        markdown = value();
      else if (a == "--quick")
        o.staged_mpi = false;
      else
        throw numacomp::Error("unknown option " + a);
    }
    if (numacomp::select_device(MPI_COMM_WORLD) < 0 || !numacomp::cuda_usable()) {
      if (rank == 0)
        std::printf("SKIPPED: no usable GPU (%s)\n", numacomp::cuda_unusable_reason().c_str());
      rc = 77;
    } else {
      const numacomp::DeviceBenchResult r = numacomp::run_device_bench(MPI_COMM_WORLD, o);
      if (rank == 0) {
        const std::string text = r.to_markdown();
        std::printf("%s", text.c_str());
        if (!markdown.empty()) std::ofstream(markdown) << text;
      }
      for (const auto& row : r.rows)
        if (row.verified && !row.identical) rc = 1;
    }
  } catch (const std::exception& e) {
    if (rank == 0) std::fprintf(stderr, "test_cuda_bench: %s\n", e.what());
    rc = 1;
  }
  MPI_Allreduce(MPI_IN_PLACE, &rc, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return rc;
}
