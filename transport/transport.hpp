// The transport interface the engine executes plans over. Transports are kept small (move bytes,
// map memory, signal progress) so that each one is easy to check and a new one easy to add.
// A transport moves bytes between ranks of one communicator with non-blocking point-to-point
// operations. Buffers handed to it must stay valid until the matching wait returns; the engine
// allocates them once per compositor and reuses them for every frame.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <mpi.h>

#include "runtime/hosts.hpp"  // split_host: the ranks a transport treats as one host

namespace numacomp {

class Transport {
 public:
  using Request = int;

  virtual ~Transport() = default;
  virtual std::string_view name() const = 0;
  virtual MPI_Comm comm() const = 0;
  int rank() const;
  int size() const;

  // Post a non-blocking send or receive. Messages between one pair with one tag arrive in order.
  virtual Request post_send(int peer, int tag, std::span<const std::byte> data) = 0;
  virtual Request post_recv(int peer, int tag, std::span<std::byte> data) = 0;
  // Wait for one request, or for every request posted so far; both may throw Error.
  virtual void wait(Request r) = 0;
  virtual void wait_all() = 0;

  // --- Memory access (zero-copy paths). -------------------------------------------------------
  // A transport that maps a peer's memory lets the engine read that peer's exposed region in place
  // (read-and-blend in one pass) instead of exchanging messages with it. The relation is
  // symmetric: maps_memory(q) on p equals maps_memory(p) on q.
  virtual bool maps_memory(int peer) const { return false; }
  bool maps_any_memory() const;
  bool maps_all_memory() const;  // every other rank's (true alone)
  // Collective over the communicator, called once: allocates `bytes` of this rank's memory that
  // mapped peers can read, and returns it (64-byte aligned). Default: plain memory, no peers.
  virtual std::byte* expose(std::size_t bytes);
  virtual const std::byte* peer_memory(int peer) const;
  // The same memory for writing (every transport that maps memory maps it read-write). The engine
  // writes a peer's memory only where that peer lent it for the purpose (the root's lent result,
  // CompositeOptions::lend_result), at a stage when the peer neither reads nor writes it itself.
  std::byte* peer_memory_for_write(int peer) const {
    return const_cast<std::byte*>(peer_memory(peer));
  }
  // Progress flags. publish(s): every write this rank made before the call is visible to a peer
  // whose await(this rank, s') with s' <= s has returned. Stages only grow. await throws Error
  // after the transport's timeout, naming the peer and stage.
  virtual void publish(std::uint64_t stage) {}
  virtual void await(int peer, std::uint64_t stage) {}
  // This rank gives up on the frame: peers awaiting it throw PeerFailed (transport/progress.hpp)
  // at once instead of waiting out the timeout. The next publish ends that.
  virtual void fail() {}

  // Bytes this rank moved to peers since construction: posted sends plus, for memory peers,
  // bytes read out of their memory (the bytes that cross between ranks either way).
  std::uint64_t bytes_sent() const { return bytes_sent_; }
  void count_bytes(std::uint64_t n) { bytes_sent_ += n; }

 protected:
  std::uint64_t bytes_sent_ = 0;

 private:
  std::vector<std::byte> plain_;  // expose() storage of the default implementation
};

// MPI point-to-point (MPI_Isend / MPI_Irecv). Works between any ranks, on one host or several.
std::unique_ptr<Transport> make_mpi_transport(MPI_Comm comm);

// Every rank's segment of a window from MPI_Win_allocate_shared over a communicator of `ranks`
// ranks, as mapped in this process (MPI_Win_shared_query), indexed by rank in that communicator.
std::vector<std::byte*> shared_segments(MPI_Win win, int ranks);

// MPI shared memory: ranks of one host (MPI_Comm_split_type, optionally cut into `virtual_hosts`
// pretend hosts for testing) map each other's exposed memory from MPI_Win_allocate_shared; ranks
// on different hosts exchange messages over MPI point-to-point.
std::unique_ptr<Transport> make_shm_transport(MPI_Comm comm, int virtual_hosts, double timeout_s);

// "auto" picks shm when some peer shares this host, else mpi; "mpi" and "shm" force one.
// Collective. With `log`, rank 0 prints the choice for every pair.
std::unique_ptr<Transport> make_transport(MPI_Comm comm, const std::string& kind, int virtual_hosts,
                                          double timeout_s, bool log);

}  // namespace numacomp
