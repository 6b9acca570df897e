// Progress counters shared by the ranks of one host: one 64-bit counter per rank, each on its own
// cache line of an MPI_Win_allocate_shared window. The memory transports (shm, CUDA IPC) use them
// to tell a peer "my memory holds stage s" without a message.
//
// Memory ordering: publish(s) is a release store of s made after the rank's writes to its exposed
// memory; await(h, s) spins on an acquire load of rank h's counter until it reaches s. The pair
// makes every store before the publish happen-before every load after the await, across
// processes, because the window is ordinary cache-coherent memory mapped into both address spaces
// (MPI's unified memory model) and lock-free 64-bit atomics are address-free.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "runtime/error.hpp"

namespace numacomp {

// Thrown by ProgressFlags::await when the awaited rank gave up on the frame (fail()): the error
// that made it give up is that rank's to report, so the waiter's is secondary.
class PeerFailed : public Error {
 public:
  explicit PeerFailed(const std::string& what) : Error(what) {}
};

class ProgressFlags {
 public:
  // Collective over `host` (ranks sharing memory): allocates the counters, all zero on return.
  ProgressFlags(MPI_Comm host, double timeout_s);
  ~ProgressFlags();
  ProgressFlags(const ProgressFlags&) = delete;
  ProgressFlags& operator=(const ProgressFlags&) = delete;

  void publish(std::uint64_t stage);
  // This rank gives up on the current frame: every await on it throws PeerFailed at once instead
  // of waiting out the timeout. The next publish (after the ranks have agreed on the failure)
  // makes the counter an ordinary stage again.
  void fail();
  // Waits until host rank `host_rank` has published `stage` or more. While it waits it yields the
  // core (oversubscribed ranks) and lets MPI progress `progress` (pending messages to other peers).
  // After the timeout it throws Error naming `who` (this rank), `peer` and both stages.
  void await(int host_rank, std::uint64_t stage, MPI_Comm progress, int who, int peer) const;

 private:
  MPI_Win win_ = MPI_WIN_NULL;
  int me_ = 0;
  double timeout_s_;
  std::vector<std::uint64_t*> flags_;  // by host rank
};

// MaxReducer for the ranks of one host: each rank writes its values into its own lines of an
// MPI_Win_allocate_shared window and publishes a sequence number (a release store after them);
// every rank awaits every other's number (acquire loads, yielding as ProgressFlags::await does)
// and takes the maximum itself. Among oversubscribed ranks this costs a rank about one turn of
// each peer on the cores, where MPI_Allreduce's exchanges in log2(ranks) steps cost several (8
// ranks on 2 cores: 30 against 69 microseconds). Values alternate between two buffers a rank: a
// rank writes reduction n + 2 only after every rank published n + 1, which each does only after
// it read everybody's values of n. A rank that never arrives is left to the watchdog, as in an
// MPI collective.
class HostMax final : public MaxReducer {
 public:
  // Collective over `comm`: null unless every rank of comm shares this rank's host (split_host
  // with `virtual_hosts`), and for one rank; `capacity`: the most values one reduction takes.
  static std::unique_ptr<HostMax> create(MPI_Comm comm, int virtual_hosts, std::size_t capacity);
  ~HostMax() override;
  HostMax(const HostMax&) = delete;
  HostMax& operator=(const HostMax&) = delete;

  void max(std::span<int> values) override;

 private:
  HostMax(MPI_Comm comm, std::size_t capacity);
  MPI_Win win_ = MPI_WIN_NULL;
  int me_ = 0;
  std::size_t capacity_;
  std::uint64_t seq_ = 0;
  std::vector<std::byte*> segments_;  // by rank: its sequence number, then its two buffers
};

}  // namespace numacomp
