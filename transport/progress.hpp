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

}  // namespace numacomp
