// Scheduling by topology: the locality order, the bottom-up choice of the k-vector, and
// a simulator of the bytes a plan pushes through every link of the topology tree. Pure functions
// of (Topology, Plan), no MPI, so every schedule can be built and checked in one process.
//
// Locality is a permutation of the ranks, so radix-k plans need no change of their own.
// A radix-k plan groups adjacent virtual ranks in
// its first round and ever longer runs later (collectives/plan.hpp). Ordering the ranks as the
// leaves of the tree, left to right, makes those runs subtrees: round 1 groups are siblings under
// the lowest switch, later rounds climb the tree, and the rounds crossing hosts (NET) come last,
// when every rank holds the fewest pixels. That is the grouping the seed paper's section 4.1
// calls bottom-up.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/topology.hpp"

namespace numacomp {

// --- the link-traffic simulator
// ---------------------------------------------------------------------

struct TrafficOptions {
  int bytes_per_pixel = 16;  // what travels per pixel (rgba32f: 16, plus 4 with depth)
  // Fraction of active (non-empty) pixels per rank, 0..1; empty means every pixel is active. A
  // transport that sends only active pixels sends `fraction * pixels * bytes_per_pixel`. Active
  // pixels are assumed spread evenly and independently, so after combining images with fractions
  // a and b the fraction is 1 - (1 - a)(1 - b).
  std::vector<double> active;
  bool gather = false;  // add the final gather of the result on `root` as a step
  int root = 0;
};

// One direction of one link: the link between a node and its parent, or an NVLink.
struct LinkLoad {
  double bytes = 0;
  int flows = 0;  // messages sharing it in this direction; above 1 they contend (paper Fig. 3)
};

struct Flow {
  int from = -1, to = -1;  // ranks
  double bytes = 0;
  bool nvlink = false;  // carried by an NVLink instead of the PCIe tree
};

struct TrafficStep {
  std::string name;  // "fold", "round 1", ..., "gather"
  std::vector<Flow> flows;
  // By node id: up[n] is the link from node n to its parent, towards the parent; down[n] the
  // same link away from it. The root's entries stay zero.
  std::vector<LinkLoad> up, down;
  // By index into Topology::nvlinks: ab is from nvlink.a to nvlink.b, ba the reverse.
  std::vector<LinkLoad> nvlink_ab, nvlink_ba;
  // By node id (GPUs only): all NVLink traffic leaving / entering the GPU. With NVSwitches every
  // pair is connected but a GPU's links are shared by all its peers, so its ports are what
  // contends.
  std::vector<LinkLoad> nvport_out, nvport_in;
  // By node id: bytes of the flows passing through the node (neither starting nor ending there).
  std::vector<double> through;
  int max_flows = 0;  // the most flows sharing one link direction (1: no contention)
};

struct Traffic {
  std::vector<TrafficStep> steps;

  double through(int node) const;                               // summed over steps
  double through_kind(const Topology& t, NodeKind kind) const;  // over all nodes of that kind
  double up(int node) const;                                    // over steps
  double down(int node) const;
  double total_bytes() const;  // sum of all flows
  int max_flows() const;       // over steps
};

// Simulates `plan` on `t` (plan.ranks must equal t.ranks()): every message of the fold, of every
// round and optionally of the gather, routed up the tree to the lowest common ancestor and down
// (or over a direct NVLink between two GPUs).
Traffic simulate_traffic(const Topology& t, const Plan& plan, const TrafficOptions& opts = {});

// Links grouped by where they lead, most contended first: into the network (NET), a host or a
// package (the SMP interconnect, SYS), a NUMA node (memory: CPU ranks and host bridges), a host
// bridge (the paper's IOH), a switch (one tier per switch depth, upper switches first), then the
// GPUs' NVLink ports. Links nearer the root are shared by more GPUs and slower (the paper's
// B_h < B_s), and NET links are the slowest of all.
struct LinkTier {
  std::string name;  // "net", "host", "package", "numa", "hostbridge", "switch@<depth>", "nvlink"
  double bytes = 0;  // both directions, all steps
  // Sum over steps of the most bytes on one link of the tier in one direction: a step lasts as
  // long as its busiest link (the paper's Eq. 2 with one bandwidth per tier).
  double cost = 0;
};
std::vector<LinkTier> link_tiers(const Topology& t, const Traffic& traffic);

// --- locality and the bottom-up k-vector
// -------------------------------------------------------------

// The ranks as the leaves of the tree left to right; ranks sharing a leaf (a GPU) by rank.
std::vector<int> locality_order(const Topology& t);

// A byte count for people: "512 B", "1.50 MiB" (binary units, two decimals above bytes).
std::string human_bytes(double bytes);

// The k-vector for compositing `ranks` (= t.ranks()) ranks in visibility order `order` (empty:
// identity): the candidate with the smallest link_tiers costs (compared tier by tier, most
// contended tier first), then the least
// contention summed over steps, then the fewest steps, then the smallest k lexicographically.
// Candidates are every ordered factorisation of every P' with P/2 <= P' <= P into factors of at
// most 16 (P' < P folds), capped to keep large P fast. On a binary tree with the locality order
// this is binary swap, as the seed paper's Theorem 1 predicts; on uneven trees and with GPU-less
// ranks it is whatever moves the fewest bytes near the root.
std::vector<int> choose_k_bottom_up(const Topology& t, const std::vector<int>& order, int ranks);

// How each round's groups sit in the tree.
struct GroupInfo {
  std::vector<int> ranks;  // front to back
  int lca = -1;            // lowest common ancestor of the members' nodes
  PathClass worst;         // the farthest pair in the group
};
struct RoundInfo {
  std::vector<GroupInfo> groups;
  PathClass worst;  // over the round's groups
};
std::vector<RoundInfo> analyze_groups(const Topology& t, const Plan& plan);

// --- the schedule the apps show and use ----------------------------------------------------------

struct ScheduleRequest {
  Strategy strategy;                  // auto: choose_k_bottom_up; otherwise resolve_k
  bool ordered = false;               // over mode: the visibility order must be kept
  std::vector<int> visibility_order;  // ordered mode; empty = 0, 1, ..., P-1
  std::int64_t pixels = 0;
  TrafficOptions traffic;
};

struct Schedule {
  std::vector<int> order;  // rank order the plan uses
  std::vector<int> k;
  Plan plan;
  Traffic traffic;
  std::vector<RoundInfo> rounds;
  // Ordered blending with a visibility order that is not the locality order: correctness keeps
  // the visibility order; these say what it costs against compositing in locality order (with
  // that order's own best k-vector for auto, the same k-vector otherwise).
  bool order_kept_for_visibility = false;
  std::vector<int> locality;
  std::vector<int> locality_k;
  Traffic locality_traffic;
  std::string explanation;  // one paragraph, for `numacomp topo`
};

// Z mode: the locality order; ordered mode: the visibility order. Throws Error for an invalid
// strategy, order or a topology whose rank count is not the plan's.
Schedule make_schedule(const Topology& t, const ScheduleRequest& request);

}  // namespace numacomp
