#include "runtime/hosts.hpp"

#include <hwloc.h>

#include <algorithm>
#include <vector>

namespace numacomp {

int virtual_host_block(int node_rank, int node_size, int virtual_hosts) {
  if (virtual_hosts <= 1 || node_size <= 0) return 0;
  return static_cast<int>(static_cast<long long>(node_rank) * virtual_hosts / node_size);
}

MPI_Comm split_host(MPI_Comm comm, int virtual_hosts) {
  MPI_Comm node;
  MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node);
  if (virtual_hosts <= 1) return node;
  int nr = 0, ns = 1;
  MPI_Comm_rank(node, &nr);
  MPI_Comm_size(node, &ns);
  MPI_Comm part;
  MPI_Comm_split(node, virtual_host_block(nr, ns, virtual_hosts), nr, &part);
  MPI_Comm_free(&node);
  return part;
}

namespace {

constexpr int kWords = 16;  // bindings of up to 1024 processing units a host

// This process's CPU binding, read with hwloc once (loading a topology takes milliseconds, and
// compositors are built often).
struct Binding {
  unsigned long set[kWords] = {};
  int units = 1;
};

const Binding& process_binding() {
  static const Binding b = [] {
    Binding r;
    hwloc_topology_t topo = nullptr;
    if (hwloc_topology_init(&topo) != 0) return r;
    if (hwloc_topology_load(topo) == 0) {
      hwloc_bitmap_t set = hwloc_bitmap_alloc();
      if (hwloc_get_cpubind(topo, set, HWLOC_CPUBIND_PROCESS) != 0)
        hwloc_bitmap_copy(set, hwloc_topology_get_allowed_cpuset(topo));
      r.units = std::max(1, hwloc_bitmap_weight(set));
      hwloc_bitmap_to_ulongs(set, kWords, r.set);
      hwloc_bitmap_free(set);
    }
    hwloc_topology_destroy(topo);
    return r;
  }();
  return b;
}

// The ranks of this rank's real host (this one included) bound to any of its units. Collective.
int binding_sharers(MPI_Comm comm) {
  const Binding& me = process_binding();
  MPI_Comm host = split_host(comm, 1);
  int n = 1;
  MPI_Comm_size(host, &n);
  std::vector<unsigned long> all(static_cast<std::size_t>(n) * kWords);
  MPI_Allgather(me.set, kWords, MPI_UNSIGNED_LONG, all.data(), kWords, MPI_UNSIGNED_LONG, host);
  MPI_Comm_free(&host);
  int sharers = 0;
  for (int r = 0; r < n; ++r) {
    bool overlap = false;
    for (int w = 0; w < kWords; ++w)
      overlap = overlap || (all[static_cast<std::size_t>(r) * kWords + w] & me.set[w]) != 0;
    sharers += overlap;
  }
  return sharers;
}

}  // namespace

bool on_one_host(MPI_Comm comm, int virtual_hosts) {
  int size = 1, host_size = 1;
  MPI_Comm_size(comm, &size);
  MPI_Comm host = split_host(comm, virtual_hosts);
  MPI_Comm_size(host, &host_size);
  MPI_Comm_free(&host);
  return host_size == size;
}

HostShape host_shape(MPI_Comm comm, int virtual_hosts) {
  HostShape s;
  s.one_host = on_one_host(comm, virtual_hosts);
  const int sharers = binding_sharers(comm), units = process_binding().units;
  s.threads = std::max(1, units / std::max(1, sharers));
  int crowded = sharers > units ? 1 : 0;
  MPI_Allreduce(MPI_IN_PLACE, &crowded, 1, MPI_INT, MPI_MAX, comm);
  s.crowded = crowded != 0;
  return s;
}

}  // namespace numacomp
