// One-process tests of the topology graph, the locality schedule and the link-traffic simulator,
// on the hand-written hwloc XML machines of tests/topologies (see the README there).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "collectives/plan.hpp"
#include "collectives/schedule.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"
#include "runtime/topology.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

const std::string kDir = NUMACOMP_TOPOLOGIES_DIR;
const std::vector<std::string> kMachines = {"ud9", "esc4000", "two-socket-8gpu", "dgx-nvswitch",
                                            "empty-leaves"};

const Topology& machine(const std::string& name) {
  static std::map<std::string, Topology> cache;
  auto it = cache.find(name);
  if (it == cache.end())
    it = cache.emplace(name, load_machine_xml(kDir + "/" + name + ".xml")).first;
  return it->second;
}

int count_kind(const Topology& t, NodeKind k) {
  return static_cast<int>(std::count_if(t.nodes.begin(), t.nodes.end(),
                                        [&](const TopoNode& n) { return n.kind == k; }));
}

std::string cls(const Topology& t, int a, int b) {
  return t.path_class(a, b).to_string();
}

// The only host bridge of a one-IOH machine: the paper's root A.
int the_hostbridge(const Topology& t) {
  int hb = -1;
  for (const auto& n : t.nodes) {
    if (n.kind == NodeKind::hostbridge) {
      EXPECT_EQ(hb, -1) << "more than one host bridge";
      hb = n.id;
    }
  }
  return hb;
}

// Simulated with one byte per pixel, so bytes count pixels.
Traffic run(const Topology& t, const std::vector<int>& k, const std::vector<int>& order,
            std::int64_t pixels) {
  TrafficOptions opts;
  opts.bytes_per_pixel = 1;
  return simulate_traffic(t, make_plan(t.ranks(), k, order, pixels), opts);
}

// Every pixel ends on exactly one rank.
void expect_tiles(const Plan& p) {
  std::vector<Range> res;
  for (const auto& r : p.rank) {
    if (!r.result.empty()) res.push_back(r.result);
  }
  std::sort(res.begin(), res.end(), [](Range a, Range b) { return a.begin < b.begin; });
  std::int64_t at = 0;
  for (Range r : res) {
    EXPECT_EQ(r.begin, at);
    at = r.end;
  }
  EXPECT_EQ(at, p.pixels);
}

// --- the machines --------------------------------------------------------------------------------

TEST(TopologyXml, Ud9IsTwoSwitchesUnderOneIoh) {
  const Topology& m = machine("ud9");
  EXPECT_EQ(count_kind(m, NodeKind::gpu), 4);
  EXPECT_EQ(count_kind(m, NodeKind::pcie_switch), 2);
  EXPECT_EQ(count_kind(m, NodeKind::hostbridge), 1);
  const Topology t = plan_placement(m, 4);
  EXPECT_EQ(cls(t, 0, 1), "PIX");
  EXPECT_EQ(cls(t, 2, 3), "PIX");
  EXPECT_EQ(cls(t, 0, 2), "PHB");
  EXPECT_EQ(cls(t, 1, 3), "PHB");
  EXPECT_EQ(cls(t, 3, 3), "X");
  EXPECT_EQ(m.node(m.gpus()[0]).link_gbs, 8.0);
}

TEST(TopologyXml, Esc4000HasTwoSwitchLevels) {
  const Topology& m = machine("esc4000");
  EXPECT_EQ(count_kind(m, NodeKind::gpu), 8);
  EXPECT_EQ(count_kind(m, NodeKind::pcie_switch), 6);
  EXPECT_EQ(count_kind(m, NodeKind::package), 2);
  const Topology t = plan_placement(m, 8);
  EXPECT_EQ(cls(t, 0, 1), "PIX");
  EXPECT_EQ(cls(t, 0, 2), "PXB");
  EXPECT_EQ(cls(t, 0, 4), "PHB");  // the paper's GPU(0,4) pair goes through the IOH
  EXPECT_EQ(cls(t, 6, 7), "PIX");
  // The 5520 IOH serves both sockets: its host bridge hangs off the host, not a package.
  const int hb = the_hostbridge(t);
  EXPECT_EQ(t.node(t.node(hb).parent).kind, NodeKind::host);
}

TEST(TopologyXml, TwoSocketServerHasNodeAndSys) {
  const Topology t = plan_placement(machine("two-socket-8gpu"), 8);
  EXPECT_EQ(cls(t, 0, 1), "PIX");
  EXPECT_EQ(cls(t, 0, 2), "NODE");
  EXPECT_EQ(cls(t, 0, 4), "SYS");
  EXPECT_EQ(cls(t, 5, 7), "NODE");
  EXPECT_EQ(count_kind(t, NodeKind::hostbridge), 4);
}

TEST(TopologyXml, NvSwitchBoxReadsTheNvlinkMatrix) {
  const Topology& m = machine("dgx-nvswitch");
  EXPECT_EQ(m.nvlinks.size(), 28u);  // every pair of 8 GPUs
  for (const auto& l : m.nvlinks) {
    EXPECT_EQ(l.bandwidth_mbs, 300000.0);
    EXPECT_EQ(l.links, 12);
  }
  const Topology t = plan_placement(m, 8);
  for (int a = 0; a < 8; ++a) {
    for (int b = 0; b < 8; ++b) EXPECT_EQ(cls(t, a, b), a == b ? "X" : "NV12");
  }
  // Two NUMA nodes per package: the extra ranks are CPU ranks on NUMA nodes 0..3 in turn.
  const Topology t10 = plan_placement(m, 10);
  EXPECT_EQ(t10.node(t10.rank_node[8]).kind, NodeKind::cpu);
  EXPECT_EQ(t10.node(t10.node(t10.rank_node[9]).parent).os_index, 1);
  EXPECT_EQ(cls(t10, 8, 9), "SYS");   // NUMA 0 and NUMA 1 of one package
  EXPECT_EQ(cls(t10, 0, 8), "NODE");  // GPU 0 sits on NUMA 0
}

// UD9's XML with an NVLink matrix added: the GPU PCI devices have gp indexes 20, 22, 26, 28.
std::string ud9_with(const std::string& distances, const std::string& misc = "") {
  std::ifstream in(kDir + "/ud9.xml");
  std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!misc.empty()) {
    const auto machine_end = xml.rfind("  </object>\n</topology>");
    xml.insert(machine_end, misc);
  }
  xml.insert(xml.rfind("</topology>"), distances);
  return xml;
}

// hwloc's XML wants the character count of each value list.
std::string values(const std::string& tag, const std::string& content) {
  return "    <" + tag + " length=\"" + std::to_string(content.size()) + "\">" + content + "</" +
         tag + ">\n";
}

TEST(TopologyXml, NvlinkMatrixOverPciDevices) {
  // NVLink bridges on pairs (0,1) with 2 links and (2,3) with 4 links.
  const std::string d =
      "  <distances2 type=\"PCIDev\" nbobjs=\"4\" kind=\"9\" name=\"NVLinkBandwidth\" "
      "indexing=\"gp\">\n" +
      values("indexes", "20 22 26 28 ") +
      values("u64values", "0 50000 0 0 50000 0 0 0 0 0 0 100000 0 0 100000 0 ") +
      "  </distances2>\n";
  const Topology t = plan_placement(load_machine_xml_text(ud9_with(d)), 4);
  EXPECT_EQ(cls(t, 0, 1), "NV2");
  EXPECT_EQ(cls(t, 2, 3), "NV4");
  EXPECT_EQ(cls(t, 0, 2), "PHB");
  // Binary swap's first round then travels over NVLink, the second through the IOH.
  const Traffic tr = run(t, {2, 2}, locality_order(t), 1024);
  for (const auto& f : tr.steps[0].flows) EXPECT_TRUE(f.nvlink);
  for (const auto& f : tr.steps[1].flows) EXPECT_FALSE(f.nvlink);
}

TEST(TopologyXml, NvlinkMatrixThroughAnNvSwitch) {
  // GPUs 0..2 reach an NVSwitch with 6 links each (150000 MB/s); GPU 3 has no NVLink. hwloc puts
  // such switches into the matrix next to the GPUs (types differ: distances2hetero).
  const std::string misc =
      "    <object type=\"Misc\" subtype=\"NVSwitch\" name=\"NVSwitch0\" gp_index=\"900\"/>\n";
  const std::string d =
      "  <distances2hetero nbobjs=\"4\" kind=\"25\" name=\"NVLinkBandwidth\">\n" +
      values("indexes", "PCIDev:20 PCIDev:22 PCIDev:26 Misc:900 ") +
      values("u64values", "0 0 0 150000 0 0 0 150000 0 0 0 150000 150000 150000 150000 0 ") +
      "  </distances2hetero>\n";
  const Topology t = plan_placement(load_machine_xml_text(ud9_with(d, misc)), 4);
  EXPECT_EQ(cls(t, 0, 1), "NV6");
  EXPECT_EQ(cls(t, 0, 2), "NV6");
  EXPECT_EQ(cls(t, 1, 2), "NV6");
  EXPECT_EQ(cls(t, 0, 3), "PHB");
  EXPECT_EQ(t.nvlinks.size(), 3u);
}

TEST(TopologyXml, EmptyLeavesTree) {
  const Topology t = plan_placement(machine("empty-leaves"), 5);
  EXPECT_EQ(cls(t, 0, 1), "PIX");
  EXPECT_EQ(cls(t, 0, 2), "PXB");
  EXPECT_EQ(cls(t, 1, 2), "PXB");
  EXPECT_EQ(cls(t, 2, 3), "PHB");
  EXPECT_EQ(cls(t, 3, 4), "PIX");
}

TEST(TopologyXml, MalformedXmlIsAClearError) {
  const std::string path = testing::TempDir() + "/numacomp-bad-topology.xml";
  {
    std::ofstream out(path);
    out << "<?xml version=\"1.0\"?>\n<topology version=\"2.0\">\n  <object type=\"Machine\" ";
  }
  try {
    load_machine_xml(path);
    FAIL() << "a truncated XML file loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_machine_xml(kDir + "/no-such-machine.xml"), Error);
  EXPECT_THROW(load_machine_xml_text("this is not XML"), Error);
  std::remove(path.c_str());
}

// A Machine (the root object) with one NUMA node and one PU; `machine` replaces the Machine
// element's attributes.
std::string one_pu_machine(const std::string& machine) {
  const std::string sets =
      "cpuset=\"0x00000001\" complete_cpuset=\"0x00000001\" nodeset=\"0x00000001\" "
      "complete_nodeset=\"0x00000001\"";
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
         "<!DOCTYPE topology SYSTEM \"hwloc2.dtd\">\n"
         "<topology version=\"2.0\">\n"
         "  <object type=\"Machine\" " +
         machine +
         ">\n"
         "    <object type=\"NUMANode\" os_index=\"0\" " +
         sets +
         " gp_index=\"3\" local_memory=\"1073741824\"/>\n"
         "    <object type=\"PU\" os_index=\"0\" " +
         sets +
         " gp_index=\"2\"/>\n"
         "  </object>\n"
         "</topology>\n";
}

// hwloc's XML reader ends an element's attribute list at the first thing that is no
// white-space separated name="value" pair, and hwloc crashed on the Machine objects below: the
// complete_cpuset after that point is never read, so the root's complete_cpuset stays null
// (tests/fuzz/corpus/fuzz_topology_xml/regress-machine-attribute-*).
TEST(TopologyXml, MangledAttributeListIsRefused) {
  const std::string sets = "nodeset=\"0x00000001\" complete_nodeset=\"0x00000001\"";
  EXPECT_EQ(load_machine_xml_text(one_pu_machine("os_index=\"0\" cpuset=\"0x00000001\" "
                                                 "complete_cpuset=\"0x00000001\" " +
                                                 sets + " gp_index=\"1\""))
                .to_text(),
            load_machine_xml_text(one_pu_machine("os_index=\"0\" cpuset=\"0x00000001\"\n"
                                                 "\tcomplete_cpuset=\"0x00000001\" " +
                                                 sets + " gp_index=\"1\" id=\"obj1\""))
                .to_text());
  const std::vector<std::pair<std::string, std::string>> refused = {
      // glued to the previous closing quote
      {"os_index=\"0\"cpuset=\"0x00000001\" " + sets + " complete_cpuset=\"0x00000001\"",
       "malformed at 'cpuset=\"0x00000001\" nodeset=\"0x00000001\"...': no white space before it"},
      // cut into another attribute's value
      {"os_index=\"0\" cpuset=\"0x00000001\" " + sets + " gp_index=\"1 complete_cpuset=\"0x1\"",
       "malformed at '0x1\"': not a name=\"value\" pair"},
      // single quotes, which libxml2 reads and hwloc's own reader does not
      {"os_index='0 complete_cpuset=\"0x00000001\"' cpuset=\"0x00000001\" " + sets,
       "malformed at 'os_index='0 complete_cpuset="},
      {"cpuset=\"0x00000001\" " + sets + "\r\n complete_cpuset=\"0x00000001\"",
       "malformed at '\\r\\n complete_cpuset=\"0x00000001\"': not a name"},
      {"cpuset=\"0x00000001\" " + sets + " Name=\"\" complete_cpuset=\"0x00000001\"",
       "malformed at 'Name=\"\" complete_cpuset"},
      {"cpuset=\"0x00000001\" " + sets + " complete_cpuset=\"0x00000001",
       "malformed at 'complete_cpuset=\"0x00000001': no closing quote"},
      {"cpuset=\"0x00000001\" " + sets + " name=\"&apos;\" complete_cpuset=\"0x00000001\"",
       "name attribute holds '&apos;', which is not an escape hwloc's XML reader knows"},
      {"cpuset=\"0x00000001\" " + sets + " complete_cpuset=\"0x1\" complete_cpuset=\"0x1\"",
       "an object element has two complete_cpuset attributes"},
      {"cpuset=\"0x00000001\" " + sets, "the root object has a cpuset but no complete_cpuset"},
      {sets, "the root object has no cpuset"},
  };
  for (const auto& [attributes, message] : refused) {
    try {
      load_machine_xml_text(one_pu_machine(attributes));
      ADD_FAILURE() << "loaded: " << attributes;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << attributes << "\n"
                                                                        << e.what();
    }
  }
}

// hwloc's libxml2 reader crashed on a document type without a system identifier
// (tests/fuzz/corpus/fuzz_topology_xml/regress-doctype-without-system-id).
TEST(TopologyXml, DoctypeWithoutSystemIdIsRefused) {
  const std::string machine =
      "os_index=\"0\" cpuset=\"0x00000001\" complete_cpuset=\"0x00000001\" nodeset=\"0x00000001\" "
      "complete_nodeset=\"0x00000001\" gp_index=\"1\"";
  const std::string xml = one_pu_machine(machine);
  const std::string doctype = "<!DOCTYPE topology SYSTEM \"hwloc2.dtd\">";
  ASSERT_NE(xml.find(doctype), std::string::npos);
  for (const std::string other :
       {"<!DOCTYPE topology>", "<!DOCTYPE topology [<!ENTITY e \"x\">]>"}) {
    std::string bad = xml;
    bad.replace(bad.find(doctype), doctype.size(), other);
    try {
      load_machine_xml_text(bad);
      ADD_FAILURE() << "loaded: " << other;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("document type declaration names no system identifier"),
                std::string::npos)
          << e.what();
    }
  }
  std::string no_doctype = xml;
  no_doctype.erase(no_doctype.find(doctype), doctype.size() + 1);
  EXPECT_EQ(load_machine_xml_text(no_doctype).to_text(), load_machine_xml_text(xml).to_text());
}

// hwloc's own XML reader (which the sanitizer runs and the topology.own_reader test use) crashed
// on a root start tag without a '>' before the document's end or its first NUL byte
// (tests/fuzz/corpus/fuzz_topology_xml/regress-own-reader-unclosed-root-*).
TEST(TopologyXml, UnterminatedDocumentIsRefused) {
  const std::string head =
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!DOCTYPE topology SYSTEM \"hwloc2.dtd\">\n";
  const std::vector<std::pair<std::string, std::string>> refused = {
      {head + "<topology version=\"2.0\"\xff" + "00001\" comple" + std::string(7, '\0') +
           "\x01obj>\n",
       "it holds a NUL byte (at byte 116)"},
      {head + "<topology version=\"2.0\" comple", "its topology element has no end ('>')"},
      {one_pu_machine("os_index=\"0\"") + std::string(1, '\0'), "it holds a NUL byte"},
  };
  for (const auto& [xml, message] : refused) {
    try {
      load_machine_xml_text(xml);
      ADD_FAILURE() << "loaded: " << xml;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
  }
  // A file too, read by hwloc itself.
  const std::string path = testing::TempDir() + "/numacomp-unterminated.xml";
  {
    std::ofstream out(path, std::ios::binary);
    out << refused[0].first;
  }
  EXPECT_THROW(load_machine_xml(path), Error);
  std::remove(path.c_str());
}

TEST(TopologyXml, ThisMachineHasCpuRanks) {
  const Topology m = load_machine_hwloc();
  m.validate();
  EXPECT_EQ(m.node(0).kind, NodeKind::host);
  const Topology t = plan_placement(m, 3);
  const int gpus = static_cast<int>(m.gpus().size());
  for (int r = 0; r < 3; ++r) {
    EXPECT_EQ(t.node(t.rank_node[r]).kind, r < gpus ? NodeKind::gpu : NodeKind::cpu);
  }
}

// --- serialization -----------------------------------------------------------------------------

TEST(TopologyText, RoundTripsEveryMachineAndPlacement) {
  for (const auto& name : kMachines) {
    for (int hosts : {1, 2, 3}) {
      for (int P : {1, 2, 5, 8, 11}) {
        if (hosts > P) continue;
        const Topology t = plan_placement(machine(name), P, hosts);
        const std::string text = t.to_text();
        const Topology back = Topology::from_text(text);
        EXPECT_TRUE(back == t) << name << " P=" << P << " hosts=" << hosts;
        EXPECT_EQ(back.to_text(), text);
        EXPECT_EQ(back.tree_text(), t.tree_text());
      }
    }
  }
  // Names with spaces, '=' and '%' survive.
  Topology t = plan_placement(machine("ud9"), 2);
  t.nodes[0].name = "my host = 100% busy";
  EXPECT_TRUE(Topology::from_text(t.to_text()) == t);
}

TEST(TopologyText, BadTextIsAnError) {
  const std::string good = plan_placement(machine("ud9"), 2).to_text();
  EXPECT_THROW(Topology::from_text(""), Error);
  EXPECT_THROW(Topology::from_text("numacomp-topology 2\nend\n"), Error);
  EXPECT_THROW(Topology::from_text(good.substr(0, good.size() - 4)), Error);  // no "end"
  std::string bad_kind = good;
  bad_kind.replace(bad_kind.find(" host "), 6, " moon ");
  EXPECT_THROW(Topology::from_text(bad_kind), Error);
  EXPECT_THROW(Topology::from_text("numacomp-topology 1\nnode 0 host -\nnode 1 gpu 5\nend\n"),
               Error);
  // Parents are fine but the ids are not depth-first preorder.
  EXPECT_THROW(Topology::from_text("numacomp-topology 1\nnode 0 host -\nnode 1 package 0 os=0\n"
                                   "node 2 package 0 os=1\nnode 3 numa 1 os=0\nend\n"),
               Error);
  // A rank on an interior node.
  EXPECT_THROW(Topology::from_text("numacomp-topology 1\nnode 0 host -\nrank 0 0\nend\n"), Error);
}

TEST(TopologyText, BusIds) {
  EXPECT_EQ(normalize_busid("0000:1A:00.0"), "0000:1a:00.0");
  EXPECT_EQ(normalize_busid("03:00.1"), "0000:03:00.1");
  EXPECT_EQ(normalize_busid("00000000:65:00.0"), "0000:65:00.0");
  EXPECT_THROW(normalize_busid("GPU-0"), Error);
  EXPECT_THROW(normalize_busid("0000:03:40.0"), Error);
}

TEST(TopologyPlacement, GpuRanksByBusIdAndErrors) {
  const Topology& m = machine("ud9");
  const auto gpus = m.gpus();
  // Ranks 0..3 run on the GPUs in the order 2, 0, 3, 1.
  std::vector<RankLocation> where(4);
  const int on[] = {2, 0, 3, 1};
  for (int r = 0; r < 4; ++r) where[r].gpu_busid = m.node(gpus[on[r]]).busid;
  const Topology t = place_ranks({m}, {0, 0, 0, 0}, where);
  EXPECT_EQ(locality_order(t), (std::vector<int>{1, 3, 0, 2}));
  EXPECT_EQ(cls(t, 1, 3), "PIX");
  where[2].gpu_busid = "0000:42:00.0";
  try {
    place_ranks({m}, {0, 0, 0, 0}, where);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rank 2"), std::string::npos) << e.what();
  }
  Config c;
  c.virtual_hosts = -2;
  EXPECT_THROW(TopologyConfig::from(c), Error);
}

// --- the seed paper's Theorem 1 ------------------------------------------------------------------
//
// What is counted: bytes_per_pixel = 1, so bytes are pixels. "Through the root" is the host bridge
// node (the paper's IOH, A_k in the proof). A binary tree root has two child links; a message from
// the left subtree to the right one goes up the left link and down the right one, so "one
// direction through the root" is the traffic on one child link in one direction (left-to-right =
// up on the left link = down on the right link), and the node's `through` total counts both
// directions. The proof's claim: after bottom-up rounds that never leave the subtrees, the last
// binary swap round moves exactly N/2 pixels through the root in each direction (M/2 GPUs on each
// side each send their N/M pixels across), and no order does better.

TEST(Theorem1, Ud9BinarySwapLocalityOrderIsMinimal) {
  const Topology t = plan_placement(machine("ud9"), 4);
  const std::int64_t N = 64 * 64;
  const int hb = the_hostbridge(t);
  const auto loc = locality_order(t);
  const Traffic tr = run(t, {2, 2}, loc, N);
  ASSERT_EQ(tr.steps.size(), 2u);
  EXPECT_EQ(tr.steps[0].through[hb], 0.0);  // round 1: pairs under their own switch
  EXPECT_EQ(tr.steps[1].through[hb], static_cast<double>(N));  // N/2 each way
  for (int sw : t.node(hb).children) {
    EXPECT_EQ(tr.steps[1].up[sw].bytes, N / 2.0);
    EXPECT_EQ(tr.steps[1].down[sw].bytes, N / 2.0);
    EXPECT_EQ(tr.steps[1].up[sw].flows, 2);  // two flows share the switch uplink: contention
  }
  EXPECT_EQ(tr.steps[0].max_flows, 1);  // round 1 (Fig. 3 top): no contention
  std::vector<int> order = identity_order(4);
  int orders = 0;
  double best = 1e300;
  do {
    const double ioh = run(t, {2, 2}, order, N).through(hb);
    EXPECT_GE(ioh, tr.through(hb)) << "order " << order[0] << order[1] << order[2] << order[3];
    best = std::min(best, ioh);
    ++orders;
  } while (std::next_permutation(order.begin(), order.end()));
  EXPECT_EQ(orders, 24);
  EXPECT_EQ(best, static_cast<double>(N));
}

TEST(Theorem1, Esc4000BinarySwapLocalityOrderIsMinimal) {
  const Topology t = plan_placement(machine("esc4000"), 8);
  const std::int64_t N = 64 * 64;
  const int hb = the_hostbridge(t);
  const auto loc = locality_order(t);
  const Traffic tr = run(t, {2, 2, 2}, loc, N);
  ASSERT_EQ(tr.steps.size(), 3u);
  EXPECT_EQ(tr.steps[0].through[hb], 0.0);
  EXPECT_EQ(tr.steps[1].through[hb], 0.0);
  ASSERT_EQ(t.node(hb).children.size(), 2u);
  const int left = t.node(hb).children[0], right = t.node(hb).children[1];
  EXPECT_EQ(tr.steps[2].up[left].bytes, N / 2.0);
  EXPECT_EQ(tr.steps[2].down[right].bytes, N / 2.0);
  EXPECT_EQ(tr.steps[2].up[right].bytes, N / 2.0);
  EXPECT_EQ(tr.steps[2].down[left].bytes, N / 2.0);
  // Every one of the 8! orders: none sends fewer bytes through the IOH.
  std::vector<int> order = identity_order(8);
  double best = 1e300;
  const Plan base = make_plan(8, {2, 2, 2}, loc, N);
  do {
    const double ioh = run(t, {2, 2, 2}, order, N).through(hb);
    ASSERT_GE(ioh, tr.through(hb));
    best = std::min(best, ioh);
  } while (std::next_permutation(order.begin(), order.end()));
  EXPECT_EQ(best, static_cast<double>(N));
  EXPECT_EQ(tr.through(hb), static_cast<double>(N));
}

TEST(Theorem1, OtherKVectorsLocalityBeatsRandomOrders) {
  test::Rng rng(20240611);
  for (const std::string name : {"ud9", "esc4000"}) {
    const int P = name == "ud9" ? 4 : 8;
    const Topology t = plan_placement(machine(name), P);
    const int hb = the_hostbridge(t);
    const std::int64_t N = 48 * 64;
    const auto loc = locality_order(t);
    const std::vector<std::vector<int>> ks =
        P == 4 ? std::vector<std::vector<int>>{{4}, {2, 2}}
               : std::vector<std::vector<int>>{{8}, {4, 2}, {2, 4}, {2, 2, 2}};
    for (const auto& k : ks) {
      const double mine = run(t, k, loc, N).through(hb);
      for (int i = 0; i < 300; ++i) {
        std::vector<int> order = identity_order(P);
        for (int j = P - 1; j > 0; --j) std::swap(order[j], order[rng.below(j + 1)]);
        EXPECT_LE(mine, run(t, k, order, N).through(hb)) << name;
      }
    }
  }
}

TEST(Theorem1, DirectSendThroughTheRootIsInequality4) {
  // (k/2)^2 * N/k pixels cross A_k in each direction for a direct send among k GPUs.
  for (const std::string name : {"ud9", "esc4000"}) {
    const int k = name == "ud9" ? 4 : 8;
    const Topology t = plan_placement(machine(name), k);
    const int hb = the_hostbridge(t);
    const std::int64_t N = 64 * 64;
    const Traffic tr = run(t, {k}, locality_order(t), N);
    const int left = t.node(hb).children[0];
    EXPECT_EQ(tr.up(left), (k / 2.0) * (k / 2.0) * N / k) << name;
    EXPECT_EQ(tr.through(hb), 2 * (k / 2.0) * (k / 2.0) * N / k) << name;
    EXPECT_EQ(tr.steps[0].up[t.rank_node[0]].flows, k - 1);  // every GPU sends k-1 messages at once
  }
  // Figure 10: [4,2] moves fewer pixels through the IOH than [2,4].
  const Topology t = plan_placement(machine("esc4000"), 8);
  const int hb = the_hostbridge(t);
  EXPECT_LT(run(t, {4, 2}, locality_order(t), 4096).through(hb),
            run(t, {2, 4}, locality_order(t), 4096).through(hb));
}

TEST(Theorem1, BottomUpChoiceIsBinarySwapOnBinaryTrees) {
  EXPECT_EQ(choose_k_bottom_up(plan_placement(machine("ud9"), 4),
                               locality_order(plan_placement(machine("ud9"), 4)), 4),
            (std::vector<int>{2, 2}));
  for (const std::string name : {"esc4000", "two-socket-8gpu", "dgx-nvswitch"}) {
    const Topology t = plan_placement(machine(name), 8);
    EXPECT_EQ(choose_k_bottom_up(t, locality_order(t), 8), (std::vector<int>{2, 2, 2})) << name;
  }
}

// --- the simulator ------------------------------------------------------------------------------

TEST(Traffic, ActivePixelsScaleBytes) {
  const Topology t = plan_placement(machine("ud9"), 4);
  const std::int64_t N = 4096;
  TrafficOptions o;
  o.bytes_per_pixel = 2;
  o.active = {0.5, 0.5, 0.5, 0.5};
  const Traffic tr = simulate_traffic(t, make_plan(4, {2, 2}, {}, N), o);
  for (const auto& f : tr.steps[0].flows) EXPECT_EQ(f.bytes, N / 2 * 2 * 0.5);
  for (const auto& f : tr.steps[1].flows) EXPECT_EQ(f.bytes, N / 4 * 2 * 0.75);  // 1-(1/2)^2 active
  o.active = {0.5, 2.0, 0, 0};
  EXPECT_THROW(simulate_traffic(t, make_plan(4, {2, 2}, {}, N), o), Error);
  o.active = {0.5};
  EXPECT_THROW(simulate_traffic(t, make_plan(4, {2, 2}, {}, N), o), Error);
}

TEST(Traffic, FoldAndGatherSteps) {
  const Topology t = plan_placement(machine("empty-leaves"), 5);
  TrafficOptions o;
  o.bytes_per_pixel = 1;
  o.gather = true;
  const Plan p = make_plan(5, {2, 2}, locality_order(t), 1000);
  const Traffic tr = simulate_traffic(t, p, o);
  ASSERT_EQ(tr.steps.size(), 4u);
  EXPECT_EQ(tr.steps[0].name, "fold");
  ASSERT_EQ(tr.steps[0].flows.size(), 1u);
  EXPECT_EQ(tr.steps[0].flows[0].from, 1);
  EXPECT_EQ(tr.steps[0].flows[0].to, 0);
  EXPECT_EQ(tr.steps[0].flows[0].bytes, 1000.0);
  EXPECT_EQ(tr.steps[3].name, "gather");
  double gathered = 0;
  for (const auto& f : tr.steps[3].flows) gathered += f.bytes;
  EXPECT_EQ(gathered, 1000.0 - p.rank[0].result.size());
  // Conservation: every byte sent up a link into a node leaves it (or ends there).
  for (const auto& st : tr.steps) {
    double sent = 0;
    for (const auto& f : st.flows) sent += f.bytes;
    double left_leaves = 0;
    for (int r = 0; r < t.ranks(); ++r) left_leaves += st.up[t.rank_node[r]].bytes;
    EXPECT_EQ(sent, left_leaves) << st.name;
  }
}

TEST(Traffic, NvlinkCarriesGpuPairs) {
  const Topology t = plan_placement(machine("dgx-nvswitch"), 8);
  const Traffic tr = run(t, {8}, locality_order(t), 8000);
  for (const auto& f : tr.steps[0].flows) EXPECT_TRUE(f.nvlink);
  for (const auto& n : t.nodes) EXPECT_EQ(tr.through(n.id), 0.0);
  EXPECT_EQ(tr.steps[0].max_flows, 7);  // a GPU's NVLink port carries all its 7 messages
  const auto tiers = link_tiers(t, tr);
  EXPECT_EQ(tiers.back().name, "nvlink");
  EXPECT_EQ(tiers.back().bytes, 8 * 7 * 1000.0);
}

// --- plans from every machine --------------------------------------------------------------------

TEST(Schedule, EveryMachineGivesValidPlans) {
  test::Rng rng(7);
  for (const auto& name : kMachines) {
    for (int hosts : {1, 2}) {
      for (int P = 1; P <= 12; ++P) {
        if (hosts > P) continue;
        const Topology t = plan_placement(machine(name), P, hosts);
        for (const char* strategy : {"auto", "bswap", "direct"}) {
          for (bool ordered : {false, true}) {
            ScheduleRequest req;
            req.strategy = Strategy::parse(strategy);
            req.ordered = ordered;
            if (ordered) {
              req.visibility_order = identity_order(P);
              for (int j = P - 1; j > 0; --j)
                std::swap(req.visibility_order[j], req.visibility_order[rng.below(j + 1)]);
            }
            req.pixels = 37 * 29;
            req.traffic.bytes_per_pixel = 20;
            const std::string what = name + " P=" + std::to_string(P) +
                                     " hosts=" + std::to_string(hosts) + " " + strategy +
                                     (ordered ? " over" : " z");
            Schedule s;
            ASSERT_NO_THROW(s = make_schedule(t, req)) << what;
            EXPECT_NO_THROW(s.plan.validate()) << what;
            expect_tiles(s.plan);
            if (ordered) {
              EXPECT_EQ(s.plan.order, req.visibility_order) << what;
              EXPECT_EQ(s.order_kept_for_visibility, req.visibility_order != s.locality) << what;
            } else {
              EXPECT_EQ(s.plan.order, locality_order(t)) << what;
            }
            // Message bytes add up to what the plan sends.
            double expect = 0;
            for (const auto& rp : s.plan.rank) {
              if (rp.fold == RankPlan::Fold::send) expect += s.plan.pixels;
              for (const auto& rd : rp.rounds)
                expect += rd.input.size() - rd.pieces[rd.position].size();
            }
            EXPECT_EQ(s.traffic.total_bytes(), expect * 20) << what;
          }
        }
      }
    }
  }
}

TEST(Schedule, OrderedModeKeepsVisibilityAndReportsTheCost) {
  const Topology t = plan_placement(machine("ud9"), 4);
  ScheduleRequest req;
  req.ordered = true;
  req.visibility_order = {0, 2, 1, 3};  // pairs (0,2) and (1,3) cross the IOH in round 1
  req.pixels = 4096;
  req.traffic.bytes_per_pixel = 1;
  const Schedule s = make_schedule(t, req);
  EXPECT_EQ(s.plan.order, req.visibility_order);
  EXPECT_TRUE(s.order_kept_for_visibility);
  const int hb = the_hostbridge(t);
  EXPECT_GT(s.traffic.through(hb), s.locality_traffic.through(hb));
  EXPECT_EQ(s.locality_traffic.through(hb), 4096.0);
  EXPECT_NE(s.explanation.find("instead of"), std::string::npos) << s.explanation;
  // Round 1 groups are contiguous runs of the visibility order, front to back.
  for (const auto& g : s.rounds[0].groups) {
    const auto it = std::find(req.visibility_order.begin(), req.visibility_order.end(), g.ranks[0]);
    EXPECT_TRUE(std::equal(g.ranks.begin(), g.ranks.end(), it));
  }
}

TEST(Schedule, RoundsClimbTheTreeAndNetComesLast) {
  for (const auto& name : kMachines) {
    for (int hosts : {1, 2, 4}) {
      for (int P : {4, 8, 16}) {
        const Topology t = plan_placement(machine(name), P, hosts);
        ScheduleRequest req;
        req.pixels = 1 << 16;
        const Schedule s = make_schedule(t, req);
        const std::string what =
            name + " P=" + std::to_string(P) + " hosts=" + std::to_string(hosts);
        bool net = false;
        for (const auto& r : s.rounds) {
          if (net) {
            EXPECT_EQ(r.worst.kind, PathClass::net) << what << ": NET round before a local one";
          }
          net |= r.worst.kind == PathClass::net;
        }
        EXPECT_EQ(net, hosts > 1) << what;
        // Only the rounds that must cross hosts do: with hosts = 2 only the last one.
        if (hosts == 2) {
          for (std::size_t i = 0; i + 1 < s.rounds.size(); ++i) {
            EXPECT_NE(s.rounds[i].worst.kind, PathClass::net) << what;
          }
        }
        // Climbing: the subtree a rank's group spans only grows, round after round. (Not on the
        // tree with empty leaves: there radix-k's fixed group sizes cannot follow the uneven
        // subtrees, and only validity is promised.)
        if (name == "empty-leaves") continue;
        std::vector<int> span(P, -1);
        for (std::size_t i = 0; i < s.rounds.size(); ++i) {
          for (const auto& g : s.rounds[i].groups) {
            for (int m : g.ranks) {
              if (span[m] >= 0) {
                EXPECT_TRUE(t.is_ancestor(g.lca, span[m]))
                    << what << " round " << i + 1 << " rank " << m;
              }
              span[m] = g.lca;
            }
          }
        }
      }
    }
  }
}

TEST(Schedule, VirtualHostsGiveNetPairs) {
  const Topology t = plan_placement(machine("ud9"), 8, 2);
  EXPECT_EQ(t.hosts().size(), 2u);
  EXPECT_EQ(t.node(0).kind, NodeKind::net);
  EXPECT_EQ(cls(t, 0, 4), "NET");
  EXPECT_EQ(cls(t, 3, 7), "NET");
  EXPECT_EQ(cls(t, 4, 5), "PIX");
  const auto k = choose_k_bottom_up(t, locality_order(t), 8);
  EXPECT_EQ(k, (std::vector<int>{2, 2, 2}));
  const Traffic tr = run(t, k, locality_order(t), 4096);
  EXPECT_EQ(tr.steps[0].through[0] + tr.steps[1].through[0], 0.0);
  EXPECT_EQ(tr.steps[2].through[0], 4096.0);  // N/2 each way across the network, last round only
}

TEST(Schedule, RanksMustMatch) {
  const Topology t = plan_placement(machine("ud9"), 4);
  EXPECT_THROW(choose_k_bottom_up(t, {}, 3), Error);
  EXPECT_THROW(simulate_traffic(t, make_plan(3, {3}, {}, 10)), Error);
}

}  // namespace
}  // namespace numacomp
