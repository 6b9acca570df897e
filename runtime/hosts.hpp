// Which ranks share a host, real or virtual. Virtual hosts exercise cross-host paths on one
// machine: each host's ranks, in rank order, are cut into contiguous blocks that pretend to be
// hosts. The transports, topology discovery and planning all cut them with virtual_host_block, so
// they agree on which ranks share a host.
#pragma once

#include <mpi.h>

namespace numacomp {

// The block (0, 1, ...) of the rank that is number node_rank of the node_size ranks of its host,
// when the host's ranks are cut into `virtual_hosts` contiguous blocks: node_rank * virtual_hosts
// / node_size, and 0 when virtual_hosts <= 1. With virtual_hosts >= node_size every rank is a block
// of its own; block numbers then skip values but still increase with node_rank.
int virtual_host_block(int node_rank, int node_size, int virtual_hosts);

// The ranks of comm that share this rank's host (MPI_Comm_split_type MPI_COMM_TYPE_SHARED), in
// their order in comm, cut into the blocks of virtual_host_block when virtual_hosts > 1 (pass 1 for
// the real host). Collective; the caller frees the result.
MPI_Comm split_host(MPI_Comm comm, int virtual_hosts);

// Whether every rank of comm shares this rank's host (split_host with `virtual_hosts`): the same
// answer on every rank, since one rank's host holds every rank exactly when all do. Collective.
bool on_one_host(MPI_Comm comm, int virtual_hosts);

// Where the ranks of comm run. Collective over comm.
struct HostShape {
  // Every rank sees the same: whether they all share one host (on_one_host), and whether on some
  // host the ranks bound to a processing unit outnumber the units of their bindings
  // (oversubscribed ranks take turns on the cores, so every step that waits for all of them costs
  // each a turn).
  bool one_host = false;
  bool crowded = false;
  // This rank's: the threads it composites with unless asked for a number, the processing units
  // of its CPU binding (hwloc) divided among the ranks of its real host whose bindings overlap
  // it, and 1 when those ranks outnumber them (oversubscribed ranks must not compete with their
  // own threads).
  int threads = 1;
};
HostShape host_shape(MPI_Comm comm, int virtual_hosts);

}  // namespace numacomp
