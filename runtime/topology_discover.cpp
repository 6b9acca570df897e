// Collective discovery: every rank describes where it runs, the descriptions are gathered, and
// every rank assembles the same topology from them. Also the configuration (read once) and the
// optional CUDA query of GPU bus ids.
#include <hwloc.h>
#include <mpi.h>

#include <algorithm>
#include <map>
#include <sstream>
#include <utility>

#include "runtime/error.hpp"
#include "runtime/hosts.hpp"
#include "runtime/topology.hpp"

#ifdef NUMACOMP_HAVE_CUDA
#include <cuda_runtime_api.h>
#endif

namespace numacomp {

namespace {

// Where this process is bound: the NUMA node (else package) whose CPUs contain its binding.
RankLocation locate_cpu_binding() {
  RankLocation loc;
  hwloc_topology_t t = nullptr;
  if (hwloc_topology_init(&t) != 0) throw Error("hwloc_topology_init failed");
  struct Guard {
    hwloc_topology_t t;
    hwloc_bitmap_t set = hwloc_bitmap_alloc();
    ~Guard() {
      hwloc_bitmap_free(set);
      hwloc_topology_destroy(t);
    }
  } g{t};
  if (hwloc_topology_load(t) != 0) throw Error("hwloc could not load this machine's topology");
  if (hwloc_get_cpubind(t, g.set, HWLOC_CPUBIND_PROCESS) != 0 &&
      hwloc_get_cpubind(t, g.set, HWLOC_CPUBIND_THREAD) != 0) {
    hwloc_bitmap_copy(g.set, hwloc_topology_get_topology_cpuset(t));  // unknown: anywhere
  }
  if (hwloc_bitmap_iszero(g.set)) hwloc_bitmap_copy(g.set, hwloc_topology_get_topology_cpuset(t));
  for (hwloc_obj_t n = nullptr; (n = hwloc_get_next_obj_by_type(t, HWLOC_OBJ_NUMANODE, n));) {
    if (n->cpuset && !hwloc_bitmap_iszero(n->cpuset) && hwloc_bitmap_isincluded(g.set, n->cpuset)) {
      loc.numa = static_cast<int>(n->os_index);
      break;
    }
  }
  for (hwloc_obj_t p = nullptr; (p = hwloc_get_next_obj_by_type(t, HWLOC_OBJ_PACKAGE, p));) {
    if (p->cpuset && hwloc_bitmap_isincluded(g.set, p->cpuset)) {
      loc.package = static_cast<int>(p->os_index);
      break;
    }
  }
  return loc;
}

std::vector<std::string> allgather_strings(MPI_Comm comm, const std::string& mine) {
  int size = 0;
  MPI_Comm_size(comm, &size);
  int len = static_cast<int>(mine.size());
  std::vector<int> lens(size), displs(size);
  MPI_Allgather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, comm);
  long long total = 0;
  for (int i = 0; i < size; ++i) {
    displs[i] = static_cast<int>(total);
    total += lens[i];
  }
  if (total > (1ll << 30)) throw Error("topology discovery: gathered descriptions too large");
  std::string all(static_cast<std::size_t>(total), '\0');
  MPI_Allgatherv(mine.data(), len, MPI_CHAR, all.data(), lens.data(), displs.data(), MPI_CHAR,
                 comm);
  std::vector<std::string> out(size);
  for (int i = 0; i < size; ++i) out[i] = all.substr(displs[i], lens[i]);
  return out;
}

// What one rank tells the others. Lines: leader rank, host name, GPU bus id (or "-"), NUMA and
// package indices, then (host leaders only) the machine's topology text.
struct Report {
  int leader = 0;
  std::string hostname;
  RankLocation where;
  std::string machine_text;

  std::string to_string() const {
    std::ostringstream s;
    s << leader << '\n'
      << hostname << '\n'
      << (where.gpu_busid.empty() ? "-" : where.gpu_busid) << '\n'
      << where.numa << ' ' << where.package << '\n'
      << machine_text;
    return s.str();
  }
  static Report parse(const std::string& text, int rank) {
    std::istringstream s(text);
    Report r;
    std::string gpu;
    if (!(s >> r.leader) || !(s.ignore(), std::getline(s, r.hostname)) || !std::getline(s, gpu) ||
        !(s >> r.where.numa >> r.where.package)) {
      throw Error("topology discovery: garbled report from rank " + std::to_string(rank));
    }
    if (gpu != "-") r.where.gpu_busid = gpu;
    s.ignore();
    std::ostringstream rest;
    rest << s.rdbuf();
    r.machine_text = rest.str();
    return r;
  }
};

}  // namespace

TopologyConfig TopologyConfig::from(const Config& c) {
  if (c.virtual_hosts < 0) {
    throw Error("NUMACOMP_VIRTUAL_HOSTS=" + std::to_string(c.virtual_hosts) +
                ": expected a positive number of hosts");
  }
  TopologyConfig t;
  t.xml_file = c.topology_file;
  t.virtual_hosts = c.virtual_hosts;
  return t;
}

std::string TopologyConfig::to_string() const {
  std::ostringstream s;
  s << "topology=" << (xml_file.empty() ? "(this machine)" : xml_file)
    << " virtual_hosts=" << virtual_hosts << " gpu=" << (gpu_busid.empty() ? "(auto)" : gpu_busid);
  return s.str();
}

std::vector<std::string> cuda_device_busids() {
  std::vector<std::string> out;
#ifdef NUMACOMP_HAVE_CUDA
  int n = 0;
  if (cudaGetDeviceCount(&n) != cudaSuccess) {
    cudaGetLastError();  // no driver or no device: a CPU-only machine, not an error
    return out;
  }
  for (int i = 0; i < n; ++i) {
    char buf[64] = {0};
    if (cudaDeviceGetPCIBusId(buf, sizeof buf, i) == cudaSuccess)
      out.push_back(normalize_busid(buf));
  }
#endif
  return out;
}

Topology discover_topology(MPI_Comm comm, const TopologyConfig& config) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);

  // Real hosts: the ranks sharing memory with us; named by their lowest rank (the leader).
  MPI_Comm local = split_host(comm, 1);
  int local_rank = 0, leader = rank;
  MPI_Comm_rank(local, &local_rank);
  MPI_Bcast(&leader, 1, MPI_INT, 0, local);
  MPI_Comm_free(&local);

  char name[MPI_MAX_PROCESSOR_NAME] = {0};
  int name_len = 0;
  MPI_Get_processor_name(name, &name_len);

  Report mine;
  mine.leader = leader;
  mine.hostname = std::string(name, name_len);
  if (mine.hostname.empty()) mine.hostname = "host";
  agree(comm, [&] {
    if (config.virtual_hosts < 0) throw Error("virtual hosts must be positive");
    if (!config.xml_file.empty()) {
      // Every rank reads the file so a bad file is reported by all of them alike.
      Topology m = load_machine_xml(config.xml_file);
      if (rank == leader) mine.machine_text = m.to_text();
      return;
    }
    Topology m = load_machine_hwloc();
    if (rank == leader) mine.machine_text = m.to_text();
    if (!config.gpu_busid.empty()) {
      mine.where.gpu_busid = normalize_busid(config.gpu_busid);
    } else if (auto ids = cuda_device_busids(); !ids.empty()) {
      // The usual assignment of GPUs to ranks on a host: local rank modulo device count.
      mine.where.gpu_busid = ids[local_rank % ids.size()];
    }
    if (mine.where.gpu_busid.empty()) {
      const RankLocation cpu = locate_cpu_binding();
      mine.where.numa = cpu.numa;
      mine.where.package = cpu.package;
    }
  });

  const auto reports_text = allgather_strings(comm, mine.to_string());
  Topology result;
  agree(comm, [&] {
    std::vector<Report> reports;
    for (int r = 0; r < size; ++r) reports.push_back(Report::parse(reports_text[r], r));
    // Real hosts, left to right by their leader rank.
    std::map<int, int> host_index;
    for (const auto& r : reports) host_index.emplace(r.leader, 0);
    int h = 0;
    for (auto& [ldr, idx] : host_index) idx = h++;
    std::vector<int> real_host(size);
    for (int r = 0; r < size; ++r) real_host[r] = host_index.at(reports[r].leader);

    std::vector<int> host_of(size);
    std::vector<int> machine_of_host;  // host -> the leader whose machine it uses
    std::vector<std::string> host_name;
    if (config.virtual_hosts > 1) {
      // Each real host's ranks cut into contiguous blocks that pretend to be hosts (for exercising
      // NET paths on one machine), the blocks of the transports (virtual_host_block); each is a
      // copy of its real host's machine. Hosts are numbered by their first rank, and named after
      // their real host and their place among its blocks.
      std::vector<int> node_rank(size), node_size(h, 0), blocks_on(h, 0);
      for (int r = 0; r < size; ++r) node_rank[r] = node_size[real_host[r]]++;
      std::map<std::pair<int, int>, int> host_index_of;  // (real host, block) -> host
      for (int r = 0; r < size; ++r) {
        const int real = real_host[r];
        const int block = virtual_host_block(node_rank[r], node_size[real], config.virtual_hosts);
        const auto [it, first] =
            host_index_of.emplace(std::pair(real, block), static_cast<int>(machine_of_host.size()));
        if (first) {
          machine_of_host.push_back(reports[r].leader);
          host_name.push_back(reports[r].hostname + "/v" + std::to_string(blocks_on[real]++));
        }
        host_of[r] = it->second;
      }
    } else {
      host_of = real_host;
      for (const auto& [ldr, idx] : host_index) {
        machine_of_host.push_back(ldr);
        host_name.push_back(reports[ldr].hostname);
      }
    }
    std::vector<Topology> machines;
    for (std::size_t i = 0; i < machine_of_host.size(); ++i) {
      Topology m = Topology::from_text(reports[machine_of_host[i]].machine_text);
      // An XML machine keeps the name it has in the file.
      if (config.xml_file.empty())
        m.nodes[0].name = host_name[i];
      else if (machine_of_host.size() > 1)
        m.nodes[0].name += "/" + std::to_string(i);
      machines.push_back(std::move(m));
    }
    if (!config.xml_file.empty()) {
      // An XML machine is not where we run: place ranks on each host as for planning.
      std::vector<std::vector<RankLocation>> per_host(machines.size());
      std::vector<int> count(machines.size(), 0), next(machines.size(), 0);
      for (int r = 0; r < size; ++r) ++count[host_of[r]];
      for (std::size_t i = 0; i < machines.size(); ++i)
        per_host[i] = default_locations(machines[i], count[i]);
      std::vector<RankLocation> where(size);
      for (int r = 0; r < size; ++r) where[r] = per_host[host_of[r]][next[host_of[r]]++];
      result = place_ranks(machines, host_of, where);
    } else {
      std::vector<RankLocation> where(size);
      for (int r = 0; r < size; ++r) where[r] = reports[r].where;
      result = place_ranks(machines, host_of, where);
    }
  });
  return result;
}

}  // namespace numacomp
