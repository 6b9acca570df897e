// Topology discovery under MPI: every rank must end up with the same graph, on this machine (CPU
// ranks when it has no GPU), on an XML machine, and split into virtual hosts; a bad XML file is
// the same CollectiveError on every rank.
#include <gtest/gtest.h>
#include <mpi.h>

#include <string>
#include <vector>

#include "collectives/schedule.hpp"
#include "runtime/error.hpp"
#include "runtime/topology.hpp"

namespace numacomp {
namespace {

const std::string kDir = NUMACOMP_TOPOLOGIES_DIR;

int rank_of() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}

int size_of() {
  int s = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &s);
  return s;
}

// True on every rank when every rank holds the same text.
bool same_everywhere(const std::string& text) {
  int len = static_cast<int>(text.size());
  int min_len = 0, max_len = 0;
  MPI_Allreduce(&len, &min_len, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  MPI_Allreduce(&len, &max_len, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (min_len != max_len) return false;
  std::string root = text;
  MPI_Bcast(root.data(), len, MPI_CHAR, 0, MPI_COMM_WORLD);
  int same = root == text, all = 0;
  MPI_Allreduce(&same, &all, 1, MPI_INT, MPI_LAND, MPI_COMM_WORLD);
  return all != 0;
}

TEST(Discovery, ThisMachine) {
  Topology t;
  EXPECT_NO_THROW(t = discover_topology(MPI_COMM_WORLD, TopologyConfig{}));
  EXPECT_EQ(t.ranks(), size_of());
  EXPECT_NO_THROW(t.validate());
  EXPECT_TRUE(same_everywhere(t.to_text()));
  const int me = t.rank_node.empty() ? -1 : t.rank_node[rank_of()];
  ASSERT_GE(me, 0);
  // No GPU here (or none CUDA can see): every rank is a CPU rank, on its NUMA node or package.
  if (t.gpus().empty()) {
    EXPECT_EQ(t.node(me).kind, NodeKind::cpu);
    EXPECT_NE(t.node(t.node(me).parent).kind, NodeKind::cpu);
  }
  // One real host: no NET pair; a schedule for it is valid.
  for (int a = 0; a < t.ranks(); ++a) {
    for (int b = 0; b < t.ranks(); ++b) EXPECT_NE(t.path_class(a, b).kind, PathClass::net);
  }
  ScheduleRequest req;
  req.pixels = 640 * 480;
  const Schedule s = make_schedule(t, req);
  EXPECT_NO_THROW(s.plan.validate());
}

TEST(Discovery, VirtualHostsShowNetPairs) {
  TopologyConfig cfg;
  cfg.virtual_hosts = 2;
  const Topology t = discover_topology(MPI_COMM_WORLD, cfg);
  const int P = size_of();
  EXPECT_TRUE(same_everywhere(t.to_text()));
  EXPECT_EQ(t.hosts().size(), P >= 2 ? 2u : 1u);
  if (P >= 2) {
    EXPECT_EQ(t.path_class(0, P - 1).to_string(), "NET");
    EXPECT_NE(t.path_class(0, P / 2 - (P / 2 > 0 ? 1 : 0)).kind, PathClass::net);
    EXPECT_EQ(t.host_of_rank(0), t.hosts()[0]);
    EXPECT_EQ(t.host_of_rank(P - 1), t.hosts()[1]);
  }
}

TEST(Discovery, XmlMachineUnderMpi) {
  TopologyConfig cfg;
  cfg.xml_file = kDir + "/ud9.xml";
  const Topology t = discover_topology(MPI_COMM_WORLD, cfg);
  EXPECT_TRUE(same_everywhere(t.to_text()));
  const int P = size_of();
  for (int r = 0; r < P; ++r) {
    EXPECT_EQ(t.node(t.rank_node[r]).kind, r < 4 ? NodeKind::gpu : NodeKind::cpu);
  }
  if (P >= 4) {
    EXPECT_EQ(t.path_class(0, 1).to_string(), "PIX");
    EXPECT_EQ(t.path_class(1, 2).to_string(), "PHB");
  }
}

TEST(Discovery, BadXmlIsTheSameErrorEverywhere) {
  TopologyConfig cfg;
  cfg.xml_file = kDir + "/does-not-exist.xml";
  std::string what;
  try {
    discover_topology(MPI_COMM_WORLD, cfg);
  } catch (const CollectiveError& e) {
    what = e.what();
  }
  EXPECT_FALSE(what.empty());
  EXPECT_NE(what.find("does-not-exist.xml"), std::string::npos) << what;
  EXPECT_TRUE(same_everywhere(what));
}

TEST(Discovery, WrongGpuIsAnError) {
  TopologyConfig cfg;
  cfg.gpu_busid = "0000:7f:1f.7";  // no such GPU on this machine
  EXPECT_THROW(discover_topology(MPI_COMM_WORLD, cfg), CollectiveError);
}

}  // namespace
}  // namespace numacomp
