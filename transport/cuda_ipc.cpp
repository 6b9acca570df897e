// CUDA IPC transport (see cuda_ipc.hpp).
//
// Memory ordering. Each rank owns one 64-bit progress counter (transport/progress.hpp) on its own
// cache line of an MPI_Win_allocate_shared window on its host (ordinary cache-coherent memory
// mapped into every process of the host; the C++ atomics below are lock-free and address-free, so
// they order accesses across processes). The chain that makes a writer's device stores visible to a
// reader:
//   1. the writer's kernels store into its exposed device memory on its stream;
//   2. the writer calls cudaStreamSynchronize: when it returns those kernels have completed, and
//      completed stores are in the device's memory system (its L2, the point of coherence for
//      every access to that memory, local or over P2P/NVLink/PCIe);
//   3. the writer's publish(s) is a release store of s, sequenced after the synchronisation;
//   4. the reader's await(writer, s) acquire-loads s or more: it happens-after the writer's step 3;
//   5. only then does the reader enqueue the kernel that loads the writer's memory; a kernel starts
//      with no stale L1 lines (L1 is not kept across launches for global loads), so it loads from
//      the memory system of step 2.
// Readers never write a peer's memory; the engine never writes a range a peer may still read in
// the same stage and ends every frame with a barrier, so a buffer is reused only after every
// reader is done with it.
//
// Why host counters and not interprocess CUDA events: a cudaStreamWaitEvent on an IPC event waits
// for whatever record was last made before the wait was enqueued, so a reader still needs to know
// that the writer has recorded the event of this stage (a host-side handshake) before it may
// enqueue the wait; the counters are that handshake, and with them the event adds nothing but
// saves one stream synchronisation per stage, which at the engine's few stages per frame is not
// worth a second protocol.
#include "transport/cuda_ipc.hpp"

#include <cuda_runtime_api.h>

#include <cstring>
#include <string>
#include <vector>

#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"
#include "runtime/hosts.hpp"

namespace numacomp {

namespace {

// What each rank tells the other ranks of its host in expose().
struct Exposed {
  cudaIpcMemHandle_t handle;
  unsigned char uuid[16];  // the exposing device's UUID (device ordinals differ between processes)
  int exported;            // 1 when cudaIpcGetMemHandle succeeded
  int device;              // its ordinal in the exposing process, for messages only
};

std::string uuid_of(int device) {
  cudaDeviceProp prop{};
  NUMACOMP_CUDA_CHECK(cudaGetDeviceProperties(&prop, device));
  return std::string(reinterpret_cast<const char*>(&prop.uuid), sizeof prop.uuid);
}

}  // namespace

CudaIpcTransport::CudaIpcTransport(MPI_Comm comm, int virtual_hosts, double timeout_s,
                                   bool allow_ipc)
    : comm_(comm), mpi_(make_mpi_transport(comm)), timeout_s_(timeout_s), allow_ipc_(allow_ipc) {
  // The same rule as the shm transport, so both agree on which ranks share a host.
  host_ = split_host(comm, virtual_hosts);
  MPI_Comm_size(host_, &host_size_);
  MPI_Comm_rank(host_, &host_me_);

  const int n = size();
  std::vector<int> all(static_cast<std::size_t>(n)), on_host(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) all[static_cast<std::size_t>(i)] = i;
  MPI_Group g_comm, g_host;
  MPI_Comm_group(comm, &g_comm);
  MPI_Comm_group(host_, &g_host);
  MPI_Group_translate_ranks(g_comm, n, all.data(), g_host, on_host.data());
  MPI_Group_free(&g_comm);
  MPI_Group_free(&g_host);
  peers_.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const int h = on_host[static_cast<std::size_t>(i)];
    peers_[static_cast<std::size_t>(i)].host_rank = h == MPI_UNDEFINED ? -1 : h;
    peers_[static_cast<std::size_t>(i)].path =
        h == MPI_UNDEFINED ? "staged via host memory (other host)" : "not set up yet";
  }

  flags_ = std::make_unique<ProgressFlags>(host_, timeout_s_);
}

CudaIpcTransport::~CudaIpcTransport() {
  // Peers may still read our memory until they are done with the last frame; the engine's frame
  // barrier guarantees that, and this barrier keeps our allocation alive until every peer has
  // closed its mapping of it. After a failed frame this rank's own copies and kernels may still be
  // reading the peers' memory: they finish before it is unmapped (their errors do not matter now).
  if (cudaDeviceSynchronize() != cudaSuccess) cudaGetLastError();
  for (Peer& p : peers_)
    if (p.mapped) cudaIpcCloseMemHandle(const_cast<std::byte*>(p.mapped));
  if (exposed_) {
    MPI_Barrier(host_);
    cudaFree(exposed_);
  }
  flags_.reset();
  MPI_Comm_free(&host_);
}

Transport::Request CudaIpcTransport::post_send(int peer, int tag, std::span<const std::byte> data) {
  bytes_sent_ += data.size();
  return mpi_->post_send(peer, tag, data);
}

Transport::Request CudaIpcTransport::post_recv(int peer, int tag, std::span<std::byte> data) {
  return mpi_->post_recv(peer, tag, data);
}

void CudaIpcTransport::wait(Request r) {
  mpi_->wait(r);
}

void CudaIpcTransport::wait_all() {
  mpi_->wait_all();
}

bool CudaIpcTransport::same_host(int peer) const {
  return peer >= 0 && peer < static_cast<int>(peers_.size()) &&
         peers_[static_cast<std::size_t>(peer)].host_rank >= 0;
}

bool CudaIpcTransport::maps_memory(int peer) const {
  return same_host(peer) && peers_[static_cast<std::size_t>(peer)].mapped != nullptr;
}

std::byte* CudaIpcTransport::expose(std::size_t bytes) {
  if (exposed_) throw Error("cuda-ipc transport: expose() may be called only once");
  std::string err;
  int device = -1;
  Exposed me{};
  try {
    NUMACOMP_CUDA_CHECK(cudaGetDevice(&device));
    NUMACOMP_CUDA_CHECK(cudaMalloc(&exposed_, std::max<std::size_t>(bytes, 256)));
    const std::string u = uuid_of(device);
    std::memcpy(me.uuid, u.data(), sizeof me.uuid);
    me.device = device;
    me.exported = cudaIpcGetMemHandle(&me.handle, exposed_) == cudaSuccess ? 1 : 0;
    if (!me.exported) cudaGetLastError();
  } catch (const std::exception& e) {
    err = e.what();
  }
  try {
    agree_on_error(comm_, err);  // an allocation failure anywhere stops every rank here
  } catch (...) {
    // Leave every rank without an exposed buffer, so the destructors agree on their barrier.
    if (exposed_) cudaFree(exposed_);
    exposed_ = nullptr;
    throw;
  }

  std::vector<Exposed> all(static_cast<std::size_t>(host_size_));
  MPI_Allgather(&me, sizeof me, MPI_BYTE, all.data(), sizeof me, MPI_BYTE, host_);

  // Try to open every host peer's memory; a pair is mapped only if both directions opened.
  std::vector<int> opened(static_cast<std::size_t>(host_size_), 0);
  std::vector<std::string> why(static_cast<std::size_t>(host_size_));
  std::vector<const std::byte*> ptr(static_cast<std::size_t>(host_size_), nullptr);
  std::vector<char> one_device(static_cast<std::size_t>(host_size_), 0);
  int visible = 0;
  if (cudaGetDeviceCount(&visible) != cudaSuccess) cudaGetLastError(), visible = 0;
  // The visible devices' UUIDs, read before the loop: a device whose properties cannot be read is
  // taken for not visible, so no rank leaves between this collective and the next.
  std::vector<std::string> uuids(static_cast<std::size_t>(visible));
  for (int d = 0; d < visible; ++d) {
    try {
      uuids[static_cast<std::size_t>(d)] = uuid_of(d);
    } catch (const std::exception&) {
      cudaGetLastError();
    }
  }
  for (int h = 0; h < host_size_; ++h) {
    if (h == host_me_) continue;
    const Exposed& e = all[static_cast<std::size_t>(h)];
    std::string& w = why[static_cast<std::size_t>(h)];
    if (!allow_ipc_) {
      w = "staged via host memory (CUDA IPC disabled)";
      continue;
    }
    if (!e.exported || !me.exported) {
      w = "staged via host memory (cudaIpcGetMemHandle failed on " +
          std::string(!me.exported ? "this rank" : "the peer") + ")";
      continue;
    }
    std::string how;
    if (std::memcmp(e.uuid, me.uuid, sizeof me.uuid) == 0) {
      how = "same device";
      one_device[static_cast<std::size_t>(h)] = 1;
    } else {
      int peer_dev = -1;
      for (int d = 0; d < visible && peer_dev < 0; ++d)
        if (!uuids[static_cast<std::size_t>(d)].empty() &&
            uuids[static_cast<std::size_t>(d)] ==
                std::string(reinterpret_cast<const char*>(e.uuid), sizeof e.uuid))
          peer_dev = d;
      int can = 0;
      if (peer_dev >= 0 && cudaDeviceCanAccessPeer(&can, device, peer_dev) != cudaSuccess)
        cudaGetLastError(), can = 0;
      if (!can) {
        w = peer_dev < 0 ? "staged via host memory (the peer's GPU is not visible here)"
                         : "staged via host memory (no peer access between devices " +
                               std::to_string(device) + " and " + std::to_string(peer_dev) + ")";
        continue;
      }
      how = "peer access, device " + std::to_string(device) + " -> " + std::to_string(peer_dev);
    }
    void* p = nullptr;
    const cudaError_t rc = cudaIpcOpenMemHandle(&p, e.handle, cudaIpcMemLazyEnablePeerAccess);
    if (rc != cudaSuccess) {
      cudaGetLastError();
      w = std::string("staged via host memory (cudaIpcOpenMemHandle failed: ") +
          cudaGetErrorString(rc) + ")";
      continue;
    }
    opened[static_cast<std::size_t>(h)] = 1;
    ptr[static_cast<std::size_t>(h)] = static_cast<const std::byte*>(p);
    w = "cuda-ipc (" + how + ")";
  }
  std::vector<int> matrix(static_cast<std::size_t>(host_size_) * host_size_);
  MPI_Allgather(opened.data(), host_size_, MPI_INT, matrix.data(), host_size_, MPI_INT, host_);
  for (Peer& p : peers_) {
    if (p.host_rank < 0 || p.host_rank == host_me_) {
      if (p.host_rank == host_me_) p.path = "self";
      continue;
    }
    const std::size_t h = static_cast<std::size_t>(p.host_rank);
    const bool back = matrix[h * host_size_ + static_cast<std::size_t>(host_me_)] != 0;
    if (opened[h] && !back) {
      cudaIpcCloseMemHandle(const_cast<std::byte*>(ptr[h]));
      ptr[h] = nullptr;
      why[h] = "staged via host memory (the peer could not open this rank's memory)";
    } else if (!opened[h] && back && why[h].empty()) {
      why[h] = "staged via host memory";
    }
    p.mapped = ptr[h];
    p.path = why[h];
    p.same_device = p.mapped != nullptr && one_device[h] != 0;
  }
  return static_cast<std::byte*>(exposed_);
}

bool CudaIpcTransport::same_device(int peer) const {
  return maps_memory(peer) && peers_[static_cast<std::size_t>(peer)].same_device;
}

const std::byte* CudaIpcTransport::peer_memory(int peer) const {
  if (!maps_memory(peer))
    throw Error("cuda-ipc transport: rank " + std::to_string(peer) + " is not mapped (" +
                path(peer) + ")");
  return peers_[static_cast<std::size_t>(peer)].mapped;
}

void CudaIpcTransport::publish(std::uint64_t stage) {
  flags_->publish(stage);
}

void CudaIpcTransport::fail() {
  flags_->fail();
}

void CudaIpcTransport::await(int peer, std::uint64_t stage) {
  if (!same_host(peer))
    throw Error("cuda-ipc transport: rank " + std::to_string(rank()) +
                " cannot await progress of rank " + std::to_string(peer) + " on another host");
  flags_->await(peers_[static_cast<std::size_t>(peer)].host_rank, stage, comm_, rank(), peer);
}

std::string CudaIpcTransport::path(int peer) const {
  if (peer < 0 || peer >= static_cast<int>(peers_.size()))
    return "no such rank " + std::to_string(peer);
  return peers_[static_cast<std::size_t>(peer)].path;
}

std::string CudaIpcTransport::describe_all() const {
  // Each rank sends its row as one string; rank 0 concatenates them.
  std::string mine;
  const int me = rank(), n = size();
  for (int p = 0; p < n; ++p)
    if (p != me)
      mine +=
          "rank " + std::to_string(me) + " -> rank " + std::to_string(p) + ": " + path(p) + "\n";
  int len = static_cast<int>(mine.size());
  std::vector<int> lens(static_cast<std::size_t>(n)), offs(static_cast<std::size_t>(n));
  MPI_Gather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, comm_);
  std::string out;
  if (me == 0) {
    int total = 0;
    for (int i = 0; i < n; ++i) offs[static_cast<std::size_t>(i)] = total, total += lens[i];
    out.resize(static_cast<std::size_t>(total));
  }
  MPI_Gatherv(mine.data(), len, MPI_CHAR, out.data(), lens.data(), offs.data(), MPI_CHAR, 0, comm_);
  return out;
}

std::unique_ptr<Transport> make_cuda_ipc_transport(MPI_Comm comm, int virtual_hosts,
                                                   double timeout_s, bool allow_ipc) {
  return std::make_unique<CudaIpcTransport>(comm, virtual_hosts, timeout_s, allow_ipc);
}

}  // namespace numacomp
