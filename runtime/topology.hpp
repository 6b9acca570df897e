// The machine as numacomp sees it, as plain data: a small tree read once from hwloc (or from
// an hwloc XML file standing for a machine we are not on), with every rank placed on a leaf, and
// serializable as text so a topology can be diffed, shown (`numacomp topo`) and replayed.
//
// Shape. The seed paper (section 3.1) models a multi-GPU node as a tree: GPUs at the leaves, PCIe
// switches inside, the I/O hub (our host bridge) at the root. We keep the whole path to the root:
//
//   net (only with several hosts) > host > package > numa > hostbridge > switch ... > gpu
//                                                         > cpu (a CPU rank's leaf)
//
// Any level may be missing (a host bridge whose locality spans both sockets hangs off the host; a
// machine without NUMA information has none). Nodes are stored in depth-first preorder, so a
// parent's id is smaller than its children's, children are listed left to right, and "the leaves
// left to right" is simply increasing node id.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "runtime/config.hpp"

namespace numacomp {

enum class NodeKind { net, host, package, numa, hostbridge, pcie_switch, gpu, cpu };
std::string_view to_string(NodeKind k);  // "net", "host", ..., "switch", "gpu", "cpu"
NodeKind parse_node_kind(std::string_view s);

struct TopoNode {
  int id = -1;
  NodeKind kind = NodeKind::host;
  int parent = -1;            // -1 only for the root (node 0)
  std::vector<int> children;  // left to right; rebuilt from `parent` by Topology::normalize
  std::string name;           // host name, "Package#0", "NUMANode#1", the model of a GPU, ...
  std::string busid;  // PCI: "0000:03:00.0" (switch: its upstream port); hostbridge "0000:[00-08]"
  int os_index = -1;  // package and numa: the OS index; cpu: the rank it stands for
  double link_gbs = 0;  // bandwidth of the link to the parent in GB/s per direction; 0 = unknown
};

// An NVLink connection between two GPU nodes (a < b). With NVSwitches every pair is connected.
struct NvLink {
  int a = -1, b = -1;
  double bandwidth_mbs = 0;  // MB/s per direction, as hwloc's "NVLinkBandwidth" matrix reports
  int links = 0;             // estimated link count (NV# in `nvidia-smi topo -m`)
  bool operator==(const NvLink&) const = default;
};

// How two ranks are connected, as `nvidia-smi topo -m` labels GPU pairs: by the worst hop on the
// path between them. Ordered from nearest to farthest.
struct PathClass {
  enum Kind { self, nvlink, pix, pxb, phb, node, sys, net };
  Kind kind = self;
  int nvlinks = 0;  // for nvlink
  // "X" (same device), "NV12", "PIX", "PXB", "PHB", "NODE", "SYS", "NET".
  std::string to_string() const;
  bool operator==(const PathClass&) const = default;
};

class Topology {
 public:
  std::vector<TopoNode> nodes;  // nodes[i].id == i, depth-first preorder, node 0 is the root
  std::vector<NvLink> nvlinks;  // sorted by (a, b)
  std::vector<int> rank_node;   // rank -> the gpu or cpu node it runs on

  int ranks() const { return static_cast<int>(rank_node.size()); }
  const TopoNode& node(int id) const;
  int depth(int id) const;                    // root = 0
  int ancestor(int id, NodeKind kind) const;  // nearest ancestor-or-self of that kind, -1 if none
  int lca(int a, int b) const;                // lowest common ancestor of two nodes
  bool is_ancestor(int a, int b) const;       // a is b or an ancestor of b
  // Tree path from node a to node b: a, ..., lca, ..., b.
  std::vector<int> path(int a, int b) const;
  const NvLink* nvlink(int gpu_a, int gpu_b) const;  // nullptr if not connected
  std::vector<int> hosts() const;                    // the host nodes, left to right
  int host_of_rank(int rank) const { return ancestor(rank_node.at(rank), NodeKind::host); }
  std::vector<int> gpus() const;  // gpu nodes, left to right

  PathClass path_class(int rank_a, int rank_b) const;
  PathClass node_path_class(int node_a, int node_b) const;

  // Line-oriented text; from_text reads it back exactly, so a topology can be diffed and replayed.
  std::string to_text() const;
  static Topology from_text(std::string_view text);
  // A tree drawing like `lstopo`, with the ranks on each leaf.
  std::string tree_text() const;

  // Rebuilds children from parents and renumbers nodes into depth-first preorder, keeping the
  // relative order of siblings (by their current id); rank_node and nvlinks follow. Builders call
  // it after adding nodes anywhere.
  void normalize();
  // Throws Error describing the first broken invariant.
  void validate() const;

  bool operator==(const Topology& o) const;
};

// --- reading machines --------------------------------------------------------------------------

// Read from hwloc once. Only what matters for compositing is kept: packages, NUMA nodes, and the
// host bridges and PCIe switches on the way to GPUs (NVIDIA display/3D controllers, PCI class
// 0x0300/0x0302); subtrees without GPUs are dropped. The result has no ranks.
//
// PCIe switches: hwloc shows a switch as its upstream port bridge with one bridge per downstream
// port below it, and the host bridge's root ports as bridges too. Counting bridges from the host
// bridge, depth 1 is a root port (folded into its host bridge), even depths are switch upstream
// ports (one switch node each) and odd depths >= 3 are downstream ports (folded into their
// switch). So GPUs behind one switch are siblings (PIX), as in `nvidia-smi topo -m`.
Topology load_machine_hwloc();                         // this machine
Topology load_machine_xml(const std::string& path);    // an hwloc XML file
Topology load_machine_xml_text(std::string_view xml);  // an hwloc XML document in memory

// Where a rank runs, as it sees itself.
struct RankLocation {
  std::string gpu_busid;  // the GPU it composites on ("0000:03:00.0"); empty for a CPU rank
  int numa = -1;          // CPU rank: OS index of the NUMA node its binding fits in, or -1
  int package = -1;       // CPU rank: OS index of the package its binding fits in, or -1
};

// Places ranks on machines. `machines[h]` is host h's machine graph (from load_machine_*),
// `host_of_rank[r]` the host of rank r and `where[r]` its location. Hosts are laid out left to
// right under a `net` root when there are several. A GPU bus id not on that host's machine is an
// Error naming the rank. A CPU rank gets its own cpu leaf under its NUMA node, else its package,
// else its host.
Topology place_ranks(const std::vector<Topology>& machines, const std::vector<int>& host_of_rank,
                     const std::vector<RankLocation>& where);

// Placement for planning, with no processes to ask: ranks are split into `hosts` contiguous blocks
// (rank r on host r * hosts / ranks), every host a copy of `machine`; on each host the first ranks
// take the GPUs left to right, the rest are CPU ranks spread round-robin over the NUMA nodes (else
// packages, else the host).
Topology plan_placement(const Topology& machine, int ranks, int hosts = 1);
// The locations plan_placement gives the first `count` ranks of one host of `machine`.
std::vector<RankLocation> default_locations(const Topology& machine, int count);

// --- discovery
// --------------------------------------------------------------------------------------

// What discovery needs to know beyond the communicator. The environment is read once, by
// numacomp::Config (NUMACOMP_TOPOLOGY, NUMACOMP_VIRTUAL_HOSTS); flags override the fields after.
struct TopologyConfig {
  std::string xml_file;   // plan for this hwloc XML machine instead of reading this one
  int virtual_hosts = 0;  // > 1: cut each host's ranks into this many (split_host)
  std::string gpu_busid;  // this rank's GPU; empty: ask CUDA (local rank modulo device count)

  static TopologyConfig from(const Config& c);  // Error for a negative virtual host count
  std::string to_string() const;
};

// Collective over comm: every rank returns the same topology with comm's ranks placed. Without
// an XML file each rank reads its own machine with hwloc and is placed by its GPU (by PCI bus id)
// or, without one, by its CPU binding; hosts come from MPI_Comm_split_type(MPI_COMM_TYPE_SHARED)
// (or the virtual hosts of the config). With an XML file every host is that machine and ranks are
// placed as plan_placement places them. Errors reach every rank (the same CollectiveError).
Topology discover_topology(MPI_Comm comm, const TopologyConfig& config);

// PCI bus ids of the visible CUDA devices, in CUDA device order; empty without CUDA or devices.
std::vector<std::string> cuda_device_busids();

// Canonical lower-case "dddd:bb:dd.f" form of a PCI bus id ("03:00.0" gets domain 0000); Error if
// it does not parse.
std::string normalize_busid(std::string_view busid);

}  // namespace numacomp
