// The GPU compositing benchmark behind `numacomp bench --device gpu`: the device engine on
// synthetic per-rank images in device memory (4 ranks sharing one GPU, 4096x4096 rgba8+depth, is
// the default configuration), against the bytes-moved bound at the GPU's measured copy bandwidth
// and against the host-staged path (copy each image to the host, composite with the CPU
// Compositor, copy the result back). Needs no CUDA headers; exists when NUMACOMP_HAVE_CUDA=1.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp {

struct DeviceBenchOptions {
  std::int64_t width = 4096, height = 4096;
  ColorFormat precision = ColorFormat::rgba8;  // input, working and output format
  Mode mode = Mode::z;                         // z: every image has depth
  Strategy strategy{};                         // auto
  std::vector<int> order;                      // visibility order; empty = rank order
  int frames = 10;                             // timed frames per path (median reported)
  int warmup = 2;
  double active = 1.0;  // fraction of each rank's pixels that hold a fragment
  // Where they lie: false, each pixel independently; true, in four rectangles a rank (a
  // renderer's objects, as `numacomp bench --pattern rects`).
  bool rects = false;
  // The sparse encoding (tile activity, TileMask): the copied input's tiles found by the engine,
  // the lent framebuffer's flagged with the pixels as a renderer would (untimed, like them).
  bool sparse = false;
  int virtual_hosts = 0;
  double timeout_s = 120;
  // Which paths to time besides the default one (the device engine over CUDA IPC, P2P read and
  // blend in one kernel pass).
  bool framebuffer = true;  // device engine, input drawn into its lent framebuffer (no load)
  bool staged_mpi = true;   // device engine, every peer staged through host memory over MPI
  bool rounds = true;       // the device engine's rounds too, where it would take one pass
  bool host_staged = true;  // D2H, CPU Compositor, H2D
  bool verify = true;       // every path's result must equal the CPU Compositor's, bit for bit
};

struct DeviceBenchRow {
  std::string path;
  double median_ms = 0;  // per frame: max over ranks of the composite() call; median over frames
  double min_ms = 0;
  double composite_ms = 0;  // the engine's own split (median of the max over ranks)
  double gather_ms = 0;
  std::uint64_t bytes_sent = 0;  // between ranks, sum over ranks, one frame
  double bytes_moved = 0;  // device-memory traffic of one frame, summed over ranks (model; 0: n/a)
  double bound_ms = 0;     // bytes_moved / copy bandwidth
  bool verified = false;   // compared with the CPU Compositor's result
  bool identical = false;  // ... and equal, bit for bit
};

struct DeviceBenchResult {
  int ranks = 0;
  int devices = 0;  // distinct GPUs the ranks use
  std::string device_name;
  std::string image;  // e.g. "4096x4096 rgba8+depth, z, 100% active"
  std::vector<int> k;
  double copy_gbs = 0;  // measured device-to-device copy bandwidth, bytes read plus written, GB/s
  std::vector<DeviceBenchRow> rows;
  std::string to_markdown() const;  // the table for docs/RESULTS.md, with a header line
};

// Collective over comm (every rank passes the same options). Selects each rank's device with
// select_device(). Throws Error (on every rank) when no GPU is usable. Results are valid on rank 0.
DeviceBenchResult run_device_bench(MPI_Comm comm, const DeviceBenchOptions& options);

}  // namespace numacomp
