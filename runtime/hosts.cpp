#include "runtime/hosts.hpp"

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

}  // namespace numacomp
