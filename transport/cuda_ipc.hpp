// CUDA IPC transport: ranks of one host whose GPUs can reach each other (the same device, or two
// devices with peer access) map each other's exposed device memory with CUDA IPC, so an engine's
// kernels read a peer's pixels in place (P2P). Everything else, and every message, goes over the
// MPI point-to-point transport this one wraps; MPI never sees a device pointer (the MPI on the
// GPU machines is not CUDA-aware), so an engine stages device data through host memory for
// unmapped peers.
//
// Setup happens once: the constructor splits the host (MPI_Comm_split_type) and creates the
// progress counters; expose() allocates this rank's device memory (cudaMalloc on the current
// device), exchanges cudaIpcMemHandle_t and device UUIDs among the host's ranks through MPI, opens
// the peers' handles and keeps them open until destruction. A pair is mapped only if both sides
// opened each other's memory, so maps_memory() is symmetric; before expose() nothing is mapped.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "transport/progress.hpp"
#include "transport/transport.hpp"

namespace numacomp {

class CudaIpcTransport final : public Transport {
 public:
  // Collective over comm, which must outlive the transport (it is not duplicated). virtual_hosts
  // > 1 cuts each host's ranks into that many contiguous blocks that act as separate hosts (so the
  // staged path can be tested on one machine). allow_ipc = false maps nothing (every peer is
  // staged). timeout_s bounds every await().
  CudaIpcTransport(MPI_Comm comm, int virtual_hosts, double timeout_s, bool allow_ipc = true);
  ~CudaIpcTransport() override;
  CudaIpcTransport(const CudaIpcTransport&) = delete;
  CudaIpcTransport& operator=(const CudaIpcTransport&) = delete;

  std::string_view name() const override { return "cuda-ipc"; }
  MPI_Comm comm() const override { return comm_; }

  Request post_send(int peer, int tag, std::span<const std::byte> data) override;
  Request post_recv(int peer, int tag, std::span<std::byte> data) override;
  void wait(Request r) override;
  void wait_all() override;

  bool maps_memory(int peer) const override;
  // Collective, once: `bytes` (at least 256) of device memory on the current device, 256-byte
  // aligned, readable by every mapped peer through peer_memory().
  std::byte* expose(std::size_t bytes) override;
  // The peer's exposed device memory, mapped into this process (a device pointer).
  const std::byte* peer_memory(int peer) const override;
  // publish(s) must follow the completion (a stream or event synchronisation) of the device work
  // that wrote the exposed memory; see the memory-ordering note in cuda_ipc.cpp.
  void publish(std::uint64_t stage) override;
  void await(int peer, std::uint64_t stage) override;
  void fail() override;

  // Whether peer's memory is mapped and lies on this rank's own device: the two ranks take turns
  // on one GPU. Valid after expose().
  bool same_device(int peer) const;
  // Whether peer shares this (possibly virtual) host: only such peers have progress counters.
  bool same_host(int peer) const;
  // Why the pair (this rank, peer) is or is not mapped, e.g. "cuda-ipc (same device)",
  // "staged via host memory (other host)". Valid after expose().
  std::string path(int peer) const;
  // Collective: every ordered pair's path, one line each, on rank 0 ("" on the other ranks).
  std::string describe_all() const;

 private:
  struct Peer {
    int host_rank = -1;                 // rank on this (virtual) host, -1 for other hosts
    const std::byte* mapped = nullptr;  // opened IPC mapping, when maps_memory
    bool same_device = false;           // mapped, and on this rank's device
    std::string path;
  };

  MPI_Comm comm_;
  std::unique_ptr<Transport> mpi_;
  double timeout_s_;
  bool allow_ipc_;
  MPI_Comm host_ = MPI_COMM_NULL;
  int host_size_ = 1, host_me_ = 0;
  std::unique_ptr<ProgressFlags> flags_;
  std::vector<Peer> peers_;  // by communicator rank
  void* exposed_ = nullptr;
};

// The transport, as the generic interface.
std::unique_ptr<Transport> make_cuda_ipc_transport(MPI_Comm comm, int virtual_hosts,
                                                   double timeout_s, bool allow_ipc = true);

}  // namespace numacomp
