// The topology graph: tree queries, path classes, text form, placement. hwloc reading lives in
// topology_hwloc.cpp, MPI discovery and configuration in topology_discover.cpp.
#include "runtime/topology.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "runtime/error.hpp"
#include "runtime/hosts.hpp"

namespace numacomp {

namespace {

constexpr std::string_view kKindNames[] = {"net",        "host",   "package", "numa",
                                           "hostbridge", "switch", "gpu",     "cpu"};

// Values in the text form are single tokens: escape what would split them.
std::string escape(std::string_view s) {
  std::string out;
  for (unsigned char c : s) {
    if (c <= ' ' || c == '%' || c == '=' || c >= 0x7f) {
      static const char* hex = "0123456789ABCDEF";
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

std::string unescape(std::string_view s, int line) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out += s[i];
      continue;
    }
    int v = 0;
    if (i + 2 >= s.size()) {
      throw Error("topology text line " + std::to_string(line) + ": truncated %-escape");
    }
    auto r = std::from_chars(s.data() + i + 1, s.data() + i + 3, v, 16);
    if (r.ec != std::errc() || r.ptr != s.data() + i + 3) {
      throw Error("topology text line " + std::to_string(line) + ": bad %-escape");
    }
    out += static_cast<char>(v);
    i += 2;
  }
  return out;
}

std::string fmt_double(double v) {
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

template <class T>
T parse_number(std::string_view s, int line, std::string_view what) {
  T v{};
  auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    throw Error("topology text line " + std::to_string(line) + ": bad " + std::string(what) + " '" +
                std::string(s) + "'");
  }
  return v;
}

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

std::string node_label(const TopoNode& n) {
  std::string s;
  switch (n.kind) {
    case NodeKind::net:
      s = "Network " + n.name;
      break;
    case NodeKind::host:
      s = "Host " + n.name;
      break;
    case NodeKind::package:
      s = "Package P#" + std::to_string(n.os_index);
      break;
    case NodeKind::numa:
      s = "NUMANode P#" + std::to_string(n.os_index);
      break;
    case NodeKind::hostbridge:
      s = "HostBridge " + n.busid;
      break;
    case NodeKind::pcie_switch:
      s = "PCIeSwitch " + n.busid;
      break;
    case NodeKind::gpu:
      s = "GPU " + n.busid + (n.name.empty() ? "" : " \"" + n.name + "\"");
      break;
    case NodeKind::cpu:
      s = "CPU rank " + std::to_string(n.os_index);
      break;
  }
  if (n.link_gbs > 0) s += " (link " + fmt_double(n.link_gbs) + " GB/s)";
  return s;
}

}  // namespace

std::string_view to_string(NodeKind k) {
  return kKindNames[static_cast<int>(k)];
}

NodeKind parse_node_kind(std::string_view s) {
  for (int i = 0; i < static_cast<int>(std::size(kKindNames)); ++i) {
    if (kKindNames[i] == s) return static_cast<NodeKind>(i);
  }
  throw Error("unknown topology node kind '" + std::string(s) + "'");
}

std::string PathClass::to_string() const {
  switch (kind) {
    case self:
      return "X";
    case nvlink:
      return "NV" + std::to_string(nvlinks);
    case pix:
      return "PIX";
    case pxb:
      return "PXB";
    case phb:
      return "PHB";
    case node:
      return "NODE";
    case sys:
      return "SYS";
    case net:
      return "NET";
  }
  return "?";
}

// --- tree queries -------------------------------------------------------------------------------

const TopoNode& Topology::node(int id) const {
  if (id < 0 || id >= static_cast<int>(nodes.size())) {
    throw Error("topology: no node " + std::to_string(id) + " (it has " +
                std::to_string(nodes.size()) + ")");
  }
  return nodes[id];
}

int Topology::depth(int id) const {
  int d = 0;
  for (int p = node(id).parent; p >= 0; p = nodes[p].parent) ++d;
  return d;
}

int Topology::ancestor(int id, NodeKind kind) const {
  for (int n = id; n >= 0; n = node(n).parent) {
    if (nodes[n].kind == kind) return n;
  }
  return -1;
}

bool Topology::is_ancestor(int a, int b) const {
  for (int n = b; n >= 0; n = node(n).parent) {
    if (n == a) return true;
  }
  return false;
}

// Walks parents ourselves (hwloc_get_common_ancestor_obj is not safe on I/O objects, and this is a
// different tree anyway): bring both to equal depth, then climb together.
int Topology::lca(int a, int b) const {
  int da = depth(a), db = depth(b);
  while (da > db) a = nodes[a].parent, --da;
  while (db > da) b = nodes[b].parent, --db;
  while (a != b) a = nodes[a].parent, b = nodes[b].parent;
  return a;
}

std::vector<int> Topology::path(int a, int b) const {
  const int l = lca(a, b);
  std::vector<int> up, down;
  for (int n = a; n != l; n = nodes[n].parent) up.push_back(n);
  for (int n = b; n != l; n = nodes[n].parent) down.push_back(n);
  up.push_back(l);
  up.insert(up.end(), down.rbegin(), down.rend());
  return up;
}

const NvLink* Topology::nvlink(int gpu_a, int gpu_b) const {
  if (gpu_a > gpu_b) std::swap(gpu_a, gpu_b);
  auto it = std::lower_bound(nvlinks.begin(), nvlinks.end(), std::pair{gpu_a, gpu_b},
                             [](const NvLink& l, std::pair<int, int> k) {
                               return std::pair{l.a, l.b} < k;
                             });
  if (it != nvlinks.end() && it->a == gpu_a && it->b == gpu_b) return &*it;
  return nullptr;
}

std::vector<int> Topology::hosts() const {
  std::vector<int> out;
  for (const auto& n : nodes) {
    if (n.kind == NodeKind::host) out.push_back(n.id);
  }
  return out;
}

std::vector<int> Topology::gpus() const {
  std::vector<int> out;
  for (const auto& n : nodes) {
    if (n.kind == NodeKind::gpu) out.push_back(n.id);
  }
  return out;
}

// The classes of `nvidia-smi topo -m`, decided by the lowest common ancestor:
//   switch     PIX if both hang directly off it (one switch on the path), else PXB;
//   hostbridge PHB;
//   numa       NODE;
//   package/host: SYS when the two sit under different packages or NUMA nodes (the path crosses
//              the SMP interconnect), else NODE (e.g. a host bridge shared by both sockets);
//   net        NET (different hosts).
// An NVLink between two GPUs overrides the PCIe class, as in nvidia-smi.
PathClass Topology::node_path_class(int a, int b) const {
  if (a == b) return {PathClass::self, 0};
  const int l = lca(a, b);
  const NodeKind k = node(l).kind;
  if (k == NodeKind::net) return {PathClass::net, 0};
  if (nodes[a].kind == NodeKind::gpu && nodes[b].kind == NodeKind::gpu) {
    if (const NvLink* nv = nvlink(a, b)) return {PathClass::nvlink, nv->links};
  }
  switch (k) {
    case NodeKind::pcie_switch:
      return {nodes[a].parent == l && nodes[b].parent == l ? PathClass::pix : PathClass::pxb, 0};
    case NodeKind::hostbridge:
      return {PathClass::phb, 0};
    case NodeKind::numa:
      return {PathClass::node, 0};
    default: {
      const int pa = ancestor(a, NodeKind::package), pb = ancestor(b, NodeKind::package);
      const int na = ancestor(a, NodeKind::numa), nb = ancestor(b, NodeKind::numa);
      const bool cross = (pa >= 0 && pb >= 0 && pa != pb) || (na >= 0 && nb >= 0 && na != nb);
      return {cross ? PathClass::sys : PathClass::node, 0};
    }
  }
}

PathClass Topology::path_class(int rank_a, int rank_b) const {
  if (rank_a == rank_b) return {PathClass::self, 0};
  return node_path_class(rank_node.at(rank_a), rank_node.at(rank_b));
}

// --- structure
// ------------------------------------------------------------------------------------

void Topology::normalize() {
  const int n = static_cast<int>(nodes.size());
  if (n == 0) throw Error("topology: no nodes");
  std::vector<std::vector<int>> kids(n);
  int root = -1;
  for (int i = 0; i < n; ++i) {
    const int p = nodes[i].parent;
    if (p < 0) {
      if (root >= 0)
        throw Error("topology: two roots (nodes " + std::to_string(root) + " and " +
                    std::to_string(i) + ")");
      root = i;
    } else if (p >= n || p == i) {
      throw Error("topology: node " + std::to_string(i) + " has invalid parent " +
                  std::to_string(p));
    } else {
      kids[p].push_back(i);
    }
  }
  if (root < 0) throw Error("topology: no root");
  std::vector<int> order, remap(n, -1);
  std::vector<int> stack{root};
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    if (remap[v] >= 0) throw Error("topology: cycle through node " + std::to_string(v));
    remap[v] = static_cast<int>(order.size());
    order.push_back(v);
    for (auto it = kids[v].rbegin(); it != kids[v].rend(); ++it) stack.push_back(*it);
  }
  if (static_cast<int>(order.size()) != n) {
    throw Error("topology: " + std::to_string(n - order.size()) + " nodes are not under the root");
  }
  std::vector<TopoNode> out(n);
  for (int i = 0; i < n; ++i) {
    TopoNode t = nodes[order[i]];
    t.id = i;
    t.parent = t.parent < 0 ? -1 : remap[t.parent];
    t.children.clear();
    out[i] = std::move(t);
  }
  for (int i = 1; i < n; ++i) out[out[i].parent].children.push_back(i);
  nodes = std::move(out);
  for (int& r : rank_node) {
    if (r < 0 || r >= n)
      throw Error("topology: a rank is placed on missing node " + std::to_string(r));
    r = remap[r];
  }
  for (auto& l : nvlinks) {
    l.a = remap.at(l.a);
    l.b = remap.at(l.b);
    if (l.a > l.b) std::swap(l.a, l.b);
  }
  std::sort(nvlinks.begin(), nvlinks.end(), [](const NvLink& x, const NvLink& y) {
    return std::pair{x.a, x.b} < std::pair{y.a, y.b};
  });
}

void Topology::validate() const {
  auto fail = [](const std::string& s) { throw Error("invalid topology: " + s); };
  const int n = static_cast<int>(nodes.size());
  if (n == 0) fail("no nodes");
  if (nodes[0].parent != -1) fail("node 0 is not the root");
  for (int i = 0; i < n; ++i) {
    const auto& v = nodes[i];
    const std::string at =
        "node " + std::to_string(i) + " (" + std::string(to_string(v.kind)) + ")";
    if (v.id != i) fail(at + " has id " + std::to_string(v.id));
    if (i > 0 && (v.parent < 0 || v.parent >= i)) {
      fail(at + ": parent " + std::to_string(v.parent) + " is not an earlier node");
    }
    int prev = i;
    for (int c : v.children) {
      if (c <= prev || c >= n || nodes[c].parent != i) fail(at + ": children out of order");
      prev = c;
    }
    if ((v.kind == NodeKind::gpu || v.kind == NodeKind::cpu) && !v.children.empty()) {
      fail(at + " has children");
    }
    if (v.kind == NodeKind::net && i != 0) fail(at + ": only the root may be the network");
    if (v.kind == NodeKind::host && i != 0 && nodes[v.parent].kind != NodeKind::net) {
      fail(at + ": a host must be the root or under the network");
    }
    if (v.kind != NodeKind::net && v.kind != NodeKind::host && ancestor(i, NodeKind::host) < 0) {
      fail(at + " is not on a host");
    }
    if (!(v.link_gbs >= 0) || !std::isfinite(v.link_gbs)) fail(at + ": bad link bandwidth");
  }
  // Depth-first preorder: visiting children left to right meets the nodes in id order.
  std::vector<int> stack{0};
  int next = 0;
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    if (v != next++) fail("nodes are not in depth-first preorder (node " + std::to_string(v) + ")");
    const auto& c = nodes[v].children;
    for (auto it = c.rbegin(); it != c.rend(); ++it) stack.push_back(*it);
  }
  if (next != n) fail("nodes not under the root");
  // Every rank on a leaf; every cpu leaf belongs to exactly its rank.
  std::vector<int> cpu_owner(n, -1);
  for (int r = 0; r < ranks(); ++r) {
    const int v = rank_node[r];
    if (v < 0 || v >= n)
      fail("rank " + std::to_string(r) + " is on missing node " + std::to_string(v));
    const auto k = nodes[v].kind;
    if (k != NodeKind::gpu && k != NodeKind::cpu) {
      fail("rank " + std::to_string(r) + " is on a " + std::string(to_string(k)) + " node");
    }
    if (k == NodeKind::cpu) {
      if (cpu_owner[v] >= 0)
        fail("ranks " + std::to_string(cpu_owner[v]) + " and " + std::to_string(r) +
             " share cpu node " + std::to_string(v));
      if (nodes[v].os_index != r)
        fail("cpu node " + std::to_string(v) + " names rank " + std::to_string(nodes[v].os_index) +
             " but rank " + std::to_string(r) + " is on it");
      cpu_owner[v] = r;
    }
  }
  for (int i = 0; i < n; ++i) {
    if (nodes[i].kind == NodeKind::cpu && cpu_owner[i] < 0)
      fail("cpu node " + std::to_string(i) + " has no rank");
  }
  for (std::size_t i = 0; i < nvlinks.size(); ++i) {
    const auto& l = nvlinks[i];
    if (l.a < 0 || l.b >= n || l.a >= l.b) fail("nvlink " + std::to_string(i) + " has bad ends");
    if (nodes[l.a].kind != NodeKind::gpu || nodes[l.b].kind != NodeKind::gpu) {
      fail("nvlink " + std::to_string(i) + " does not join two GPUs");
    }
    if (i > 0 && std::pair{nvlinks[i - 1].a, nvlinks[i - 1].b} >= std::pair{l.a, l.b}) {
      fail("nvlinks not sorted or duplicated");
    }
    if (!(l.bandwidth_mbs > 0) || l.links < 1)
      fail("nvlink " + std::to_string(i) + " has no bandwidth");
  }
}

bool Topology::operator==(const Topology& o) const {
  if (nodes.size() != o.nodes.size() || rank_node != o.rank_node || !(nvlinks == o.nvlinks))
    return false;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const auto &a = nodes[i], &b = o.nodes[i];
    if (a.id != b.id || a.kind != b.kind || a.parent != b.parent || a.children != b.children ||
        a.name != b.name || a.busid != b.busid || a.os_index != b.os_index ||
        a.link_gbs != b.link_gbs) {
      return false;
    }
  }
  return true;
}

// --- text ----------------------------------------------------------------------------------------

// Format, one record per line:
//   numacomp-topology 1
//   node <id> <kind> <parent or -> [name=..] [bus=..] [os=..] [link=..]
//   nvlink <gpu a> <gpu b> <MB/s> <links>
//   rank <rank> <node>
//   end
std::string Topology::to_text() const {
  std::ostringstream s;
  s << "numacomp-topology 1\n";
  for (const auto& n : nodes) {
    s << "node " << n.id << ' ' << to_string(n.kind) << ' ';
    if (n.parent < 0)
      s << '-';
    else
      s << n.parent;
    if (!n.name.empty()) s << " name=" << escape(n.name);
    if (!n.busid.empty()) s << " bus=" << escape(n.busid);
    if (n.os_index >= 0) s << " os=" << n.os_index;
    if (n.link_gbs > 0) s << " link=" << fmt_double(n.link_gbs);
    s << '\n';
  }
  for (const auto& l : nvlinks) {
    s << "nvlink " << l.a << ' ' << l.b << ' ' << fmt_double(l.bandwidth_mbs) << ' ' << l.links
      << '\n';
  }
  for (int r = 0; r < ranks(); ++r) s << "rank " << r << ' ' << rank_node[r] << '\n';
  s << "end\n";
  return s.str();
}

Topology Topology::from_text(std::string_view text) {
  Topology t;
  int line_no = 0;
  bool header = false, ended = false;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t nl = text.find('\n', pos);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    ++line_no;
    auto tok = split_ws(line);
    if (tok.empty() || tok[0].front() == '#') continue;
    auto bad = [&](const std::string& why) {
      throw Error("topology text line " + std::to_string(line_no) + ": " + why);
    };
    if (ended) bad("text after 'end'");
    if (!header) {
      if (tok.size() != 2 || tok[0] != "numacomp-topology") bad("expected 'numacomp-topology 1'");
      if (tok[1] != "1") bad("unsupported version " + std::string(tok[1]));
      header = true;
      continue;
    }
    if (tok[0] == "node") {
      if (tok.size() < 4) bad("node needs id, kind and parent");
      TopoNode n;
      n.id = parse_number<int>(tok[1], line_no, "node id");
      if (n.id != static_cast<int>(t.nodes.size())) bad("node ids must count up from 0");
      try {
        n.kind = parse_node_kind(tok[2]);
      } catch (const Error& e) {
        bad(e.what());
      }
      n.parent = tok[3] == "-" ? -1 : parse_number<int>(tok[3], line_no, "parent");
      for (std::size_t i = 4; i < tok.size(); ++i) {
        auto eq = tok[i].find('=');
        if (eq == std::string_view::npos)
          bad("expected key=value, got '" + std::string(tok[i]) + "'");
        auto key = tok[i].substr(0, eq), val = tok[i].substr(eq + 1);
        if (key == "name")
          n.name = unescape(val, line_no);
        else if (key == "bus")
          n.busid = unescape(val, line_no);
        else if (key == "os")
          n.os_index = parse_number<int>(val, line_no, "os index");
        else if (key == "link")
          n.link_gbs = parse_number<double>(val, line_no, "link bandwidth");
        else
          bad("unknown key '" + std::string(key) + "'");
      }
      t.nodes.push_back(std::move(n));
    } else if (tok[0] == "nvlink") {
      if (tok.size() != 5) bad("nvlink needs a, b, bandwidth and links");
      NvLink l;
      l.a = parse_number<int>(tok[1], line_no, "nvlink end");
      l.b = parse_number<int>(tok[2], line_no, "nvlink end");
      l.bandwidth_mbs = parse_number<double>(tok[3], line_no, "nvlink bandwidth");
      l.links = parse_number<int>(tok[4], line_no, "nvlink count");
      t.nvlinks.push_back(l);
    } else if (tok[0] == "rank") {
      if (tok.size() != 3) bad("rank needs rank and node");
      const int r = parse_number<int>(tok[1], line_no, "rank");
      if (r != t.ranks()) bad("ranks must count up from 0");
      t.rank_node.push_back(parse_number<int>(tok[2], line_no, "rank node"));
    } else if (tok[0] == "end") {
      ended = true;
    } else {
      bad("unknown record '" + std::string(tok[0]) + "'");
    }
  }
  if (!header) throw Error("topology text: empty (expected 'numacomp-topology 1')");
  if (!ended) throw Error("topology text: missing 'end' (truncated?)");
  // Children are implied by parents; ids are already preorder if the text came from to_text.
  for (auto& n : t.nodes) n.children.clear();
  for (const auto& n : t.nodes) {
    if (n.parent >= static_cast<int>(t.nodes.size()) || (n.parent < 0 && n.id != 0)) {
      throw Error("topology text: node " + std::to_string(n.id) + " has invalid parent");
    }
  }
  for (const auto& n : t.nodes) {
    if (n.parent >= 0) t.nodes[n.parent].children.push_back(n.id);
  }
  t.validate();
  return t;
}

std::string Topology::tree_text() const {
  std::vector<std::vector<int>> on(nodes.size());
  for (int r = 0; r < ranks(); ++r) on[rank_node[r]].push_back(r);
  std::ostringstream s;
  for (const auto& n : nodes) {
    s << std::string(2 * depth(n.id), ' ') << node_label(n);
    if (!on[n.id].empty() && n.kind != NodeKind::cpu) {
      s << (on[n.id].size() == 1 ? "  rank " : "  ranks ");
      for (std::size_t i = 0; i < on[n.id].size(); ++i) s << (i ? "," : "") << on[n.id][i];
    }
    s << '\n';
  }
  for (const auto& l : nvlinks) {
    s << "NVLink " << nodes[l.a].busid << " <-> " << nodes[l.b].busid << ": "
      << fmt_double(l.bandwidth_mbs) << " MB/s (NV" << l.links << ")\n";
  }
  return s.str();
}

// --- placement -----------------------------------------------------------------------------------

std::string normalize_busid(std::string_view busid) {
  std::string s;
  for (char c : busid) {
    if (c != ' ' && c != '\n') s += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  unsigned dom = 0, bus = 0, dev = 0, fn = 0;
  char tail = 0;
  int n = std::sscanf(s.c_str(), "%x:%x:%x.%x%c", &dom, &bus, &dev, &fn, &tail);
  if (n != 4) {
    dom = 0;
    n = std::sscanf(s.c_str(), "%x:%x.%x%c", &bus, &dev, &fn, &tail);
    if (n != 3)
      throw Error("'" + std::string(busid) + "' is not a PCI bus id (expected dddd:bb:dd.f)");
  }
  if (dom > 0xffffffffu || bus > 0xff || dev > 0x1f || fn > 7) {
    throw Error("'" + std::string(busid) + "' is not a PCI bus id (field out of range)");
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04x:%02x:%02x.%x", dom, bus, dev, fn);
  return buf;
}

Topology place_ranks(const std::vector<Topology>& machines, const std::vector<int>& host_of_rank,
                     const std::vector<RankLocation>& where) {
  if (machines.empty()) throw Error("place_ranks: no machines");
  if (host_of_rank.size() != where.size())
    throw Error("place_ranks: one host and location per rank");
  Topology t;
  const bool multi = machines.size() > 1;
  if (multi) t.nodes.push_back(TopoNode{0, NodeKind::net, -1, {}, "network", "", -1, 0});
  std::vector<int> base;
  for (const auto& m : machines) {
    if (m.nodes.empty() || m.nodes[0].kind != NodeKind::host) {
      throw Error("place_ranks: a machine graph must have a host at its root");
    }
    if (m.ranks() != 0) throw Error("place_ranks: machine graphs must not have ranks yet");
    const int off = static_cast<int>(t.nodes.size());
    base.push_back(off);
    for (const auto& n : m.nodes) {
      TopoNode c = n;
      c.id += off;
      c.parent = n.parent < 0 ? (multi ? 0 : -1) : n.parent + off;
      c.children.clear();
      t.nodes.push_back(std::move(c));
    }
    for (auto l : m.nvlinks) {
      l.a += off;
      l.b += off;
      t.nvlinks.push_back(l);
    }
  }
  t.rank_node.assign(where.size(), -1);
  for (std::size_t r = 0; r < where.size(); ++r) {
    const int h = host_of_rank[r];
    if (h < 0 || h >= static_cast<int>(machines.size())) {
      throw Error("rank " + std::to_string(r) + ": host " + std::to_string(h) + " does not exist");
    }
    const Topology& m = machines[h];
    const int off = base[h];
    const auto& w = where[r];
    if (!w.gpu_busid.empty()) {
      const std::string bus = normalize_busid(w.gpu_busid);
      int found = -1;
      for (const auto& n : m.nodes) {
        if (n.kind == NodeKind::gpu && n.busid == bus) found = n.id + off;
      }
      if (found < 0) {
        throw Error("rank " + std::to_string(r) + ": GPU " + bus +
                    " is not an NVIDIA GPU on host " + m.nodes[0].name + " (its topology lists " +
                    std::to_string(m.gpus().size()) + " GPUs)");
      }
      t.rank_node[r] = found;
      continue;
    }
    int parent = off;  // the host
    int pkg = -1, numa = -1;
    for (const auto& n : m.nodes) {
      if (n.kind == NodeKind::numa && n.os_index == w.numa && w.numa >= 0) numa = n.id + off;
      if (n.kind == NodeKind::package && n.os_index == w.package && w.package >= 0)
        pkg = n.id + off;
    }
    if (numa >= 0)
      parent = numa;
    else if (pkg >= 0)
      parent = pkg;
    TopoNode c{static_cast<int>(t.nodes.size()),
               NodeKind::cpu,
               parent,
               {},
               "",
               "",
               static_cast<int>(r),
               0};
    t.rank_node[r] = c.id;
    t.nodes.push_back(std::move(c));
  }
  t.normalize();
  t.validate();
  return t;
}

std::vector<RankLocation> default_locations(const Topology& machine, int count) {
  std::vector<int> gpus;
  std::vector<int> numas, packages;
  for (const auto& n : machine.nodes) {
    if (n.kind == NodeKind::gpu) gpus.push_back(n.id);
    if (n.kind == NodeKind::numa) numas.push_back(n.os_index);
    if (n.kind == NodeKind::package) packages.push_back(n.os_index);
  }
  std::vector<RankLocation> where(std::max(count, 0));
  for (int i = 0; i < count; ++i) {
    if (i < static_cast<int>(gpus.size())) {
      where[i].gpu_busid = machine.nodes[gpus[i]].busid;
      continue;
    }
    const std::size_t j = static_cast<std::size_t>(i) - gpus.size();
    if (!numas.empty())
      where[i].numa = numas[j % numas.size()];
    else if (!packages.empty())
      where[i].package = packages[j % packages.size()];
  }
  return where;
}

Topology plan_placement(const Topology& machine, int ranks, int hosts) {
  if (ranks < 1)
    throw Error("plan_placement: need at least one rank, got " + std::to_string(ranks));
  if (hosts < 1)
    throw Error("plan_placement: need at least one host, got " + std::to_string(hosts));
  hosts = std::min(hosts, ranks);
  if (machine.nodes.empty() || machine.nodes[0].kind != NodeKind::host || machine.ranks() != 0) {
    throw Error("plan_placement: expects a machine graph (a host at the root, no ranks)");
  }
  std::vector<Topology> machines(hosts, machine);
  if (hosts > 1) {
    for (int h = 0; h < hosts; ++h) machines[h].nodes[0].name += "/" + std::to_string(h);
  }
  std::vector<int> host_of(ranks), count(hosts, 0);
  for (int r = 0; r < ranks; ++r) {
    host_of[r] = virtual_host_block(r, ranks, hosts);  // the ranks of one host, cut as at run time
    ++count[host_of[r]];
  }
  std::vector<RankLocation> where;
  for (int h = 0; h < hosts; ++h) {
    auto w = default_locations(machine, count[h]);
    where.insert(where.end(), w.begin(), w.end());
  }
  return place_ranks(machines, host_of, where);
}

}  // namespace numacomp
