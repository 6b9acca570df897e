// Reading a machine with hwloc into the topology graph (runtime/topology.hpp says what is kept).
#include <hwloc.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string_view>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/topology.hpp"

namespace numacomp {

namespace {

// A bridge's upstream type as a plain number. hwloc's XML reader stores whatever number the
// document's bridge_type says, and reading a value the enum does not name through the enum type
// is undefined behaviour.
int upstream_type(hwloc_obj_t bridge) {
  int v = 0;
  static_assert(sizeof bridge->attr->bridge.upstream_type == sizeof v);
  std::memcpy(&v, &bridge->attr->bridge.upstream_type, sizeof v);
  return v;
}

// Owns an hwloc topology; the destructor runs on every error path.
struct Hwloc {
  hwloc_topology_t t = nullptr;
  Hwloc() {
    if (hwloc_topology_init(&t) != 0) throw Error("hwloc_topology_init failed");
    // hwloc drops every I/O object by default. Keep them all: NVSwitches (PCI devices of a class
    // hwloc does not deem important) and Misc objects can be ends of the NVLink matrix, and
    // everything leading to no GPU is pruned afterwards anyway.
    hwloc_topology_set_io_types_filter(t, HWLOC_TYPE_FILTER_KEEP_ALL);
    hwloc_topology_set_type_filter(t, HWLOC_OBJ_MISC, HWLOC_TYPE_FILTER_KEEP_ALL);
  }
  ~Hwloc() {
    if (t) hwloc_topology_destroy(t);
  }
  Hwloc(const Hwloc&) = delete;
  Hwloc& operator=(const Hwloc&) = delete;
};

bool is_gpu(hwloc_obj_t o) {
  if (o->type != HWLOC_OBJ_PCI_DEVICE) return false;
  const auto& p = o->attr->pcidev;
  // NVIDIA (0x10de) VGA (0x0300) or 3D (0x0302) controllers. Server BMCs (e.g. ASPEED) are VGA
  // controllers too, hence the vendor test.
  return p.vendor_id == 0x10de && (p.class_id == 0x0300 || p.class_id == 0x0302);
}

std::string busid_of(const hwloc_obj_attr_u::hwloc_pcidev_attr_s& p) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04x:%02x:%02x.%x", static_cast<unsigned>(p.domain), p.bus, p.dev,
                p.func);
  return buf;
}

class Converter {
 public:
  explicit Converter(hwloc_topology_t topo) : topo_(topo) {}

  Topology run() {
    hwloc_obj_t root = hwloc_get_root_obj(topo_);
    const char* host = hwloc_obj_get_info_by_name(root, "HostName");
    add(NodeKind::host, -1, host && *host ? host : "localhost");
    std::map<unsigned, int> package_node;  // os index -> graph node
    for (hwloc_obj_t p = nullptr; (p = hwloc_get_next_obj_by_type(topo_, HWLOC_OBJ_PACKAGE, p));) {
      const int id = add(NodeKind::package, 0, "Package#" + std::to_string(p->os_index));
      t_.nodes[id].os_index = static_cast<int>(p->os_index);
      package_node[p->logical_index] = id;
    }
    for (hwloc_obj_t n = nullptr; (n = hwloc_get_next_obj_by_type(topo_, HWLOC_OBJ_NUMANODE, n));) {
      hwloc_obj_t pkg = hwloc_get_ancestor_obj_by_type(topo_, HWLOC_OBJ_PACKAGE, n);
      const int parent = pkg ? package_node.at(pkg->logical_index) : 0;
      const int id = add(NodeKind::numa, parent, "NUMANode#" + std::to_string(n->os_index));
      t_.nodes[id].os_index = static_cast<int>(n->os_index);
      numa_node_[n->os_index] = id;
    }
    for (hwloc_obj_t b = nullptr; (b = hwloc_get_next_bridge(topo_, b));) {
      if (upstream_type(b) != HWLOC_OBJ_BRIDGE_HOST) continue;
      // A host bridge belongs where its locality does: one NUMA node, else its package, else the
      // whole host (e.g. an I/O hub shared by both sockets).
      hwloc_obj_t local = hwloc_get_non_io_ancestor_obj(topo_, b);
      int parent = 0;
      if (local && local->nodeset && hwloc_bitmap_weight(local->nodeset) == 1) {
        auto it = numa_node_.find(static_cast<unsigned>(hwloc_bitmap_first(local->nodeset)));
        if (it != numa_node_.end()) parent = it->second;
      }
      if (parent == 0 && local) {
        hwloc_obj_t pkg = local->type == HWLOC_OBJ_PACKAGE
                              ? local
                              : hwloc_get_ancestor_obj_by_type(topo_, HWLOC_OBJ_PACKAGE, local);
        if (pkg) parent = package_node.at(pkg->logical_index);
      }
      const auto& d = b->attr->bridge.downstream.pci;
      char buf[48];
      std::snprintf(buf, sizeof buf, "%04x:[%02x-%02x]", static_cast<unsigned>(d.domain),
                    d.secondary_bus, d.subordinate_bus);
      const int hb = add(NodeKind::hostbridge, parent, "");
      t_.nodes[hb].busid = buf;
      pci_children(b, hb, 0);
    }
    read_nvlinks();
    prune();
    t_.normalize();
    t_.validate();
    return std::move(t_);
  }

 private:
  int add(NodeKind k, int parent, std::string name) {
    const int id = static_cast<int>(t_.nodes.size());
    TopoNode n;
    n.id = id;
    n.kind = k;
    n.parent = parent;
    n.name = std::move(name);
    t_.nodes.push_back(std::move(n));
    return id;
  }

  // bridge_depth: PCI-to-PCI bridges from the host bridge down to `obj` (0 for the host bridge).
  void pci_children(hwloc_obj_t obj, int graph_parent, int bridge_depth) {
    for (hwloc_obj_t c = obj->io_first_child; c; c = c->next_sibling) {
      if (c->type == HWLOC_OBJ_BRIDGE && upstream_type(c) == HWLOC_OBJ_BRIDGE_PCI) {
        const int d = bridge_depth + 1;
        if (d >= 2 && d % 2 == 0) {
          // A switch upstream port: one switch node; its downstream ports (odd depths) fold in.
          const int sw = add(NodeKind::pcie_switch, graph_parent, "");
          t_.nodes[sw].busid = busid_of(c->attr->bridge.upstream.pci);
          t_.nodes[sw].link_gbs = positive(c->attr->bridge.upstream.pci.linkspeed);
          pci_children(c, sw, d);
        } else {
          pci_children(c, graph_parent, d);  // root port or downstream port
        }
      } else if (is_gpu(c)) {
        const char* model = hwloc_obj_get_info_by_name(c, "PCIDevice");
        char ids[32];
        std::snprintf(ids, sizeof ids, "NVIDIA %04x", c->attr->pcidev.device_id);
        const int g = add(NodeKind::gpu, graph_parent, model && *model ? model : ids);
        t_.nodes[g].busid = busid_of(c->attr->pcidev);
        t_.nodes[g].link_gbs = positive(c->attr->pcidev.linkspeed);
        gpu_by_bus_[t_.nodes[g].busid] = g;
      }
    }
  }

  static double positive(float v) {
    return std::isfinite(v) && v > 0 ? static_cast<double>(v) : 0.0;
  }

  // The GPU graph node an object of the NVLink matrix stands for: a GPU PCI device, or an OS
  // device (NVML's "nvml0") below one. -1 for anything else (NVSwitch ports, POWER NVLink ports).
  int gpu_of(hwloc_obj_t o) {
    for (; o && o->type == HWLOC_OBJ_OS_DEVICE; o = o->parent) {
    }
    if (!o || o->type != HWLOC_OBJ_PCI_DEVICE) return -1;
    auto it = gpu_by_bus_.find(busid_of(o->attr->pcidev));
    return it == gpu_by_bus_.end() ? -1 : it->second;
  }

  // hwloc reports NVLinks (from NVML, or an XML file) as a bandwidth matrix named
  // "NVLinkBandwidth" in MB/s. With NVSwitches the matrix also holds the switches (heterogeneous
  // types): a GPU pair then gets, through every switch, the smaller of its two bandwidths to it.
  void read_nvlinks() {
    unsigned nr = 0;
    if (hwloc_distances_get_by_name(topo_, "NVLinkBandwidth", &nr, nullptr, 0) != 0 || nr == 0)
      return;
    std::vector<hwloc_distances_s*> d(nr);
    if (hwloc_distances_get_by_name(topo_, "NVLinkBandwidth", &nr, d.data(), 0) != 0) return;
    std::map<std::pair<int, int>, double> bw;
    for (unsigned m = 0; m < nr; ++m) {
      const unsigned n = d[m]->nbobjs;
      std::vector<int> g(n);
      for (unsigned i = 0; i < n; ++i) g[i] = gpu_of(d[m]->objs[i]);
      auto v = [&](unsigned i, unsigned j) { return static_cast<double>(d[m]->values[i * n + j]); };
      for (unsigned i = 0; i < n; ++i) {
        for (unsigned j = 0; j < n; ++j) {
          if (i == j || g[i] < 0 || g[j] < 0 || g[i] >= g[j]) continue;
          double b = v(i, j);
          for (unsigned h = 0; h < n; ++h) {
            if (g[h] < 0 && h != i && h != j) b += std::min(v(i, h), v(h, j));
          }
          if (b > 0) bw[{g[i], g[j]}] += b;
        }
      }
      hwloc_distances_release(topo_, d[m]);
    }
    for (const auto& [k, b] : bw) {
      // NV#: hwloc counts 25000 MB/s per link for NVLink 2 and later (20000 for NVLink 1, which
      // therefore reads one link low here).
      const int links = std::max(1, static_cast<int>(std::lround(b / 25000.0)));
      t_.nvlinks.push_back(NvLink{k.first, k.second, b, links});
    }
  }

  // Drop host bridges and switches that lead to no GPU: they carry no compositing traffic.
  void prune() {
    const int n = static_cast<int>(t_.nodes.size());
    std::vector<char> keep(n, 0);
    // Parents were added before their children, so one backwards pass sees every child first.
    for (int i = n - 1; i >= 0; --i) {
      const auto k = t_.nodes[i].kind;
      if (k == NodeKind::gpu || k == NodeKind::host || k == NodeKind::package ||
          k == NodeKind::numa) {
        keep[i] = 1;
      }
      if (keep[i] && k == NodeKind::gpu) {
        for (int p = t_.nodes[i].parent; p >= 0 && !keep[p]; p = t_.nodes[p].parent) keep[p] = 1;
      }
    }
    std::vector<int> remap(n, -1);
    std::vector<TopoNode> out;
    for (int i = 0; i < n; ++i) {
      if (!keep[i]) continue;
      remap[i] = static_cast<int>(out.size());
      TopoNode c = t_.nodes[i];
      c.id = remap[i];
      c.parent = c.parent < 0 ? -1 : remap[c.parent];
      out.push_back(std::move(c));
    }
    for (auto& l : t_.nvlinks) {
      l.a = remap[l.a];
      l.b = remap[l.b];
    }
    t_.nodes = std::move(out);
  }

  hwloc_topology_t topo_;
  Topology t_;
  std::map<unsigned, int> numa_node_;
  std::map<std::string, int> gpu_by_bus_;
};

Topology load(Hwloc& h, const std::string& source, bool xml) {
  errno = 0;
  if (hwloc_topology_load(h.t) != 0) {
    // XML content errors surface here (hwloc_topology_set_xml only opens the file).
    throw Error("hwloc could not load the topology of " + source + ": " +
                (xml ? std::string("not a valid hwloc XML topology (HWLOC_XML_VERBOSE=1 lstopo "
                                   "--input FILE says why)")
                     : std::string(std::strerror(errno))));
  }
  return Converter(h.t).run();
}

// The pre-check: hwloc's XML readers (2.9) crash on some documents, which are refused here before
// hwloc sees them. `source` names the document in messages.
Error bad_xml(const std::string& source, const std::string& why) {
  return Error("cannot read hwloc XML topology " + source + ": " + why +
               " (not a valid hwloc XML topology)");
}

// Up to 40 bytes of `s` for a message, control characters and other bytes outside printable
// ASCII escaped.
std::string excerpt(std::string_view s) {
  std::string out;
  for (const char c : s.substr(0, 40)) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else if (u < 0x20 || u >= 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", u);
      out += buf;
    } else {
      out += c;
    }
  }
  return s.size() > 40 ? out + "..." : out;
}

struct XmlAttribute {
  std::string_view name, value;
};

// The attributes of one object element; `rest` is its text after "<object" up to its '>'.
//
// hwloc's own XML reader (topology-xml-nolibxml.c, which hwloc uses where its libxml2 plugin is
// absent or HWLOC_LIBXML_IMPORT=0) takes an element's attributes one at a time: white space
// (' ', '\t', '\n'), a name of the letters a-z and '_', '="', a value up to the next '"' with
// hwloc's escapes only (&#10; &#13; &#9; &quot; &lt; &gt; &amp;). The first thing that is not such
// an attribute silently ends the list: what follows in the element is never read. libxml2 reads
// more (single quotes, '\r', white space around '=', names with digits or upper case, other
// escapes), which hwloc's writer never produces. So the list is read here as hwloc's reader reads
// it and anything left over is refused, so that the attributes checked are exactly those both
// readers take. Searching the element's text instead found attributes hwloc never reads: one glued
// to the previous closing quote (`os_index="0"cpuset="0x1"`), or cut into another's value
// (`gp_index="1 complete_cpuset="0x1"`), after which hwloc's reader had a cpuset without its
// complete_cpuset and crashed (in hwloc_insert_object_by_parent for the root object).
std::vector<XmlAttribute> object_attributes(std::string_view rest, const std::string& source) {
  auto space = [](char c) { return c == ' ' || c == '\t' || c == '\n'; };
  auto name_char = [](char c) { return (c >= 'a' && c <= 'z') || c == '_'; };
  auto malformed = [&](std::size_t at, const char* why) {
    return bad_xml(source, "an object element's attribute list is malformed at '" +
                               excerpt(rest.substr(at)) + "': " + why +
                               " (hwloc's XML reader takes name=\"value\" pairs separated by white "
                               "space, names of a-z and '_')");
  };
  std::vector<XmlAttribute> out;
  std::size_t i = 0;
  for (;;) {
    const std::size_t gap = i;
    while (i < rest.size() && space(rest[i])) ++i;
    if (i == rest.size() || (rest[i] == '/' && i + 1 == rest.size())) return out;  // '>' or "/>"
    const std::size_t name_begin = i;
    while (i < rest.size() && name_char(rest[i])) ++i;
    if (i == name_begin || rest.substr(i, 2) != "=\"")
      throw malformed(name_begin, "not a name=\"value\" pair");
    if (name_begin == gap) throw malformed(name_begin, "no white space before it");
    const std::string_view name = rest.substr(name_begin, i - name_begin);
    const std::size_t value_begin = i + 2;
    const std::size_t value_end = rest.find('"', value_begin);
    if (value_end == std::string_view::npos) throw malformed(name_begin, "no closing quote");
    const std::string_view value = rest.substr(value_begin, value_end - value_begin);
    if (value.find('<') != std::string_view::npos)
      throw bad_xml(source, "an object's " + std::string(name) + " attribute holds a '<'");
    for (std::size_t a = value.find('&'); a != std::string_view::npos; a = value.find('&', a + 1)) {
      const std::string_view from = value.substr(a);
      bool known = false;
      for (const std::string_view e : {"&#10;", "&#13;", "&#9;", "&quot;", "&lt;", "&gt;", "&amp;"})
        known = known || from.substr(0, e.size()) == e;
      if (!known)
        throw bad_xml(source, "an object's " + std::string(name) + " attribute holds '" +
                                  excerpt(from.substr(0, 8)) +
                                  "', which is not an escape hwloc's XML reader knows");
    }
    for (const XmlAttribute& seen : out)
      if (seen.name == name)
        throw bad_xml(source, "an object element has two " + std::string(name) + " attributes");
    out.push_back({name, value});
    i = value_end + 1;
  }
}

// hwloc's XML reader (2.9) trusts an object's sets: when an object has a cpuset or nodeset without
// the matching complete_cpuset or complete_nodeset, or a set whose value is not a bitmap, the set
// stays null and inserting the object dereferences it (the root object's complete sets take every
// PU's and NUMA node's bit). `root`: the document's first object, hwloc's root.
void check_object_sets(const std::vector<XmlAttribute>& attributes, bool root,
                       const std::string& source) {
  auto value = [&](std::string_view name) -> std::string_view {
    for (const XmlAttribute& a : attributes)
      if (a.name == name) return a.value;
    return std::string_view{nullptr, 0};
  };
  // hwloc's bitmap syntax: comma-separated words 0x<hex>, the first possibly 0xf...f (infinite).
  auto bitmap = [](std::string_view v) {
    if (v.empty()) return false;
    for (std::size_t i = 0; i <= v.size();) {
      const std::size_t e = std::min(v.find(',', i), v.size());
      std::string_view word = v.substr(i, e - i);
      if (word.substr(0, 2) != "0x" || word.size() == 2) return false;
      if (word != "0xf...f")
        for (const char c : word.substr(2))
          if (!std::isxdigit(static_cast<unsigned char>(c))) return false;
      i = e + 1;
    }
    return true;
  };
  for (const std::string set : {"cpuset", "nodeset"}) {
    for (const std::string& name : {set, "complete_" + set, "allowed_" + set}) {
      const std::string_view v = value(name);
      if (v.data() != nullptr && !bitmap(v))
        throw bad_xml(source, "an object's " + name + " is not a bitmap: '" + excerpt(v) + "'");
    }
    if (value(set).data() != nullptr && value("complete_" + set).data() == nullptr)
      throw bad_xml(source, std::string(root ? "the root object" : "an object") + " has a " + set +
                                " but no complete_" + set);
  }
  if (root && value("cpuset").data() == nullptr)
    throw bad_xml(source, "the root object has no cpuset");
}

// hwloc's libxml2 reader (2.9; hwloc's default where its libxml2 plugin is installed, as with
// Debian's libhwloc-plugins) compares the document type's system identifier with "hwloc2.dtd"
// without looking whether there is one: `<!DOCTYPE topology>` or `<!DOCTYPE topology [...]>`
// crashes it (strcmp on a null pointer). hwloc writes `<!DOCTYPE topology SYSTEM "hwloc2.dtd">`.
void check_doctype(std::string_view xml, const std::string& source) {
  auto space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  for (std::size_t at = xml.find("<!DOCTYPE"); at != std::string_view::npos;
       at = xml.find("<!DOCTYPE", at + 1)) {
    std::size_t i = at + 9;
    while (i < xml.size() && space(xml[i])) ++i;
    while (i < xml.size() && !space(xml[i]) && xml[i] != '>' && xml[i] != '[') ++i;  // its name
    while (i < xml.size() && space(xml[i])) ++i;
    const std::string_view id = xml.substr(i, 6);
    if (id != "SYSTEM" && id != "PUBLIC")
      throw bad_xml(source,
                    "its document type declaration names no system identifier (hwloc "
                    "writes <!DOCTYPE topology SYSTEM \"hwloc2.dtd\">)");
  }
}

// hwloc's own XML reader (2.9; numacomp's where libxml2 is not installed or HWLOC_LIBXML_IMPORT=0)
// works on C strings: a NUL byte ends the document there, and where the root element's start tag
// `<topology version="X.Y"` has no '>' before that end, it reads on from the address 1 (one past
// the null pointer strchr gave it) and crashes. XML allows no NUL byte (its Char production
// leaves out #x0).
void check_terminated(std::string_view xml, const std::string& source) {
  if (const std::size_t nul = xml.find('\0'); nul != std::string_view::npos)
    throw bad_xml(source, "it holds a NUL byte (at byte " + std::to_string(nul) +
                              "), which XML does not allow");
  if (const std::size_t root = xml.find("<topology");
      root != std::string_view::npos && xml.find('>', root) == std::string_view::npos)
    throw bad_xml(source, "its topology element has no end ('>')");
}

void check_xml(std::string_view xml, const std::string& source) {
  check_terminated(xml, source);
  check_doctype(xml, source);
  bool root = true;
  for (std::size_t at = xml.find("<object"); at != std::string_view::npos;
       at = xml.find("<object", at + 1)) {
    const std::size_t begin = at + 7;
    // Another element whose name begins with "object" is none of hwloc's objects.
    if (begin < xml.size() && !(xml[begin] == ' ' || xml[begin] == '\t' || xml[begin] == '\n' ||
                                xml[begin] == '\r' || xml[begin] == '>' || xml[begin] == '/'))
      continue;
    const std::size_t end = xml.find('>', begin);
    if (end == std::string_view::npos) throw bad_xml(source, "an object element has no end ('>')");
    check_object_sets(object_attributes(xml.substr(begin, end - begin), source), root, source);
    root = false;
  }
}

}  // namespace

Topology load_machine_hwloc() {
  Hwloc h;
  return load(h, "this machine", false);
}

Topology load_machine_xml(const std::string& path) {
  Hwloc h;
  // hwloc_topology_set_xml fails for unreadable or malformed files; if we ignored that, load()
  // would silently read this machine instead.
  {
    std::ifstream in(path, std::ios::binary);
    if (in) {
      std::ostringstream text;
      text << in.rdbuf();
      check_xml(text.str(), "'" + path + "'");
    }
  }
  errno = 0;
  if (hwloc_topology_set_xml(h.t, path.c_str()) != 0) {
    const int e = errno;
    const bool io = e == ENOENT || e == EACCES || e == EISDIR;
    throw Error("cannot read hwloc XML topology '" + path + "': " +
                (io ? std::string(std::strerror(e)) : std::string("not a valid hwloc XML file")) +
                " (check it with: lstopo --input " + path + ")");
  }
  return load(h, "'" + path + "'", true);
}

Topology load_machine_xml_text(std::string_view xml) {
  Hwloc h;
  if (xml.size() >= static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw Error("cannot read hwloc XML topology from memory: the document is too large");
  check_xml(xml, "from memory");
  std::string buf(xml);
  errno = 0;
  if (hwloc_topology_set_xmlbuffer(h.t, buf.c_str(), static_cast<int>(buf.size()) + 1) != 0) {
    throw Error("cannot read hwloc XML topology from memory: not a valid hwloc XML document");
  }
  return load(h, "an XML document", true);
}

}  // namespace numacomp
