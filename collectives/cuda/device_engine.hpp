// The device engine: executes a compositing Plan (collectives/plan.hpp) on images in GPU memory,
// producing exactly the CPU Compositor's result (bit for bit, every mode and format).
//
// Each rank's working image lives in device memory, allocated once and exposed to the ranks of its
// host through CUDA IPC (transport/cuda_ipc.hpp). In a round every rank blends the pieces of its
// group members straight out of their device memory into its own piece in one fused kernel (P2P
// read-and-blend), in the CPU engine's fixed order: the members in front of it nearest first, then
// the members behind it nearest first. Peers that cannot be mapped (another host, no peer access,
// or forced with transport "mpi") are staged through pinned host memory with MPI point-to-point.
// Progress counters order the rounds (a rank reads a peer's piece only after the peer published
// the previous round), and a barrier ends each frame so no rank overwrites its memory while a peer
// still reads it.
//
// This header needs no CUDA headers; it exists only when numacomp is built with CUDA
// (NUMACOMP_HAVE_CUDA=1).
#pragma once

#include <mpi.h>

#include <cstdint>
#include <memory>
#include <string>

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "runtime/image.hpp"

namespace numacomp {

struct DeviceEngineConfig {
  // How peers are reached: "auto" (CUDA IPC with every same-host peer whose GPU can reach ours,
  // host-staged MPI for the others), "cuda" (like auto, but an unmappable peer on the same host is
  // an error), "mpi" or "shm" (every peer staged through host memory over MPI point-to-point).
  // Empty: CompositeOptions::transport, or auto when that is empty too.
  std::string transport;
  int virtual_hosts = 0;       // > 1: pretend each host is that many hosts (tests the staged path)
  double timeout_s = 120;      // longest wait for a peer's progress before failing
  bool log_transport = false;  // rank 0 prints every pair's path to stderr at construction
  bool copy_then_blend = false;  // copy each mapped peer's piece locally (cudaMemcpyAsync) before
                                 // blending, instead of reading it in the kernel; for measurement
};

class DeviceEngine {
 public:
  // Collective over comm, which the caller has duplicated for this engine and keeps alive (and
  // frees) after the engine. `plan` is the plan for comm's size and width * height pixels (every
  // rank passes the same plan and options; a mismatch or invalid argument throws the same Error on
  // every rank). Uses the calling thread's current CUDA device (see select_device in device.hpp).
  // Of the options, the device engine implements mode (z, over or depth), precision, root and
  // gather with the dense encoding (no sparse pieces, wire formats, opaque colour or interleaving:
  // those are refused with an Error); the plan supplies strategy and order.
  DeviceEngine(MPI_Comm comm, const Plan& plan, const CompositeOptions& opts, std::int64_t width,
               std::int64_t height, const DeviceEngineConfig& config = {});
  ~DeviceEngine();
  DeviceEngine(const DeviceEngine&) = delete;
  DeviceEngine& operator=(const DeviceEngine&) = delete;

  // Collective; the same contract as Compositor::composite, except that `input` (any colour
  // format, depth in z and depth mode; depth mode reads no colour, which may be null) must be in
  // device memory, and `output` may be in device or host memory (depth mode writes its colour
  // empty, and needs its depth plane). The input is never modified. FrameStats::bytes_sent counts
  // the bytes this rank read from mapped peers plus the bytes it sent to staged peers. Ordering:
  // the engine runs on its own stream, which is ordered after work the caller put on the legacy
  // default stream; work on the caller's other streams that writes the input (or touches the
  // output) must be complete (cudaStreamSynchronize) before the call. composite() returns when the
  // output is written and the input is no longer read.
  FrameStats composite(const ConstImageView& input, const ImageView& output);

  const Plan& plan() const;
  const CompositeOptions& options() const;
  ImageDesc working_desc() const;
  Range owned() const;  // the range this rank holds after composite() (empty if folded away)
  // Collective: each pair's path ("cuda-ipc (same device)", "staged via host memory (...)"), one
  // line per ordered pair, on rank 0 ("" elsewhere).
  std::string describe_paths() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace numacomp
