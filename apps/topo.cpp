// `numacomp topo`: the topology numacomp sees (or plans for), the path class of every rank pair,
// the radix-k schedule it would use there, and the bytes that schedule pushes through every switch
// and host bridge (the paper's IOH), as text or JSON.
//
// Without --ranks the ranks are this job's: under mpirun each rank is placed where it runs (its
// GPU, else its CPU binding), or on the --topology machine as plan_placement places them. With
// --ranks P it plans for P ranks on the machine (this one or --topology) without running them.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "collectives/plan.hpp"
#include "collectives/schedule.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/topology.hpp"

namespace numacomp::apps {

namespace {

struct TopoFlags {
  std::string topology;  // hwloc XML, or numacomp topology text (from --save)
  int ranks = 0;
  int virtual_hosts = -1;
  std::string strategy = "auto";
  std::string mode = "z";
  std::string order;
  std::string precision = "rgba32f";
  int bytes_per_pixel = 0;
  std::string active;
  std::int64_t width = 1024, height = 1024;
  bool gather = false;
  bool json = false;
  std::string save;
};

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open topology file '" + path + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<double> parse_active(const std::string& s, int ranks) {
  std::vector<double> out;
  if (s.empty()) return out;
  std::stringstream in(s);
  std::string tok;
  while (std::getline(in, tok, ',')) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(tok, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != tok.size() || tok.empty() || !(v >= 0 && v <= 1)) {
      throw Error("--active '" + s + "': '" + tok + "' is not a fraction in [0, 1]");
    }
    out.push_back(v);
  }
  if (out.size() == 1) out.assign(ranks, out[0]);
  if (static_cast<int>(out.size()) != ranks) {
    throw Error("--active has " + std::to_string(out.size()) + " fractions for " +
                std::to_string(ranks) + " ranks (give one, or one per rank)");
  }
  return out;
}

std::string node_name(const Topology& t, int id) {
  const TopoNode& n = t.node(id);
  switch (n.kind) {
    case NodeKind::net:
      return "network";
    case NodeKind::host:
      return "host " + n.name;
    case NodeKind::package:
      return "package P#" + std::to_string(n.os_index);
    case NodeKind::numa:
      return "NUMA P#" + std::to_string(n.os_index);
    case NodeKind::hostbridge:
      return "hostbridge " + n.busid;
    case NodeKind::pcie_switch:
      return "switch " + n.busid;
    case NodeKind::gpu:
      return "GPU " + n.busid;
    case NodeKind::cpu:
      return "CPU rank " + std::to_string(n.os_index);
  }
  return "?";
}

// The interior nodes traffic can pass through, left to right.
std::vector<int> interior_nodes(const Topology& t) {
  std::vector<int> out;
  for (const auto& n : t.nodes) {
    if (!n.children.empty()) out.push_back(n.id);
  }
  return out;
}

std::string path_matrix_text(const Topology& t) {
  const int P = t.ranks();
  std::ostringstream s;
  if (P > 32) {
    // Too wide to read: count the pairs of each class instead (--json has the matrix).
    std::map<std::string, long long> count;
    for (int a = 0; a < P; ++a) {
      for (int b = a + 1; b < P; ++b) ++count[t.path_class(a, b).to_string()];
    }
    s << "rank pairs by class:";
    for (const auto& [c, n] : count) s << "  " << c << " " << n;
    s << "\n";
    return s.str();
  }
  s << "       ";
  for (int b = 0; b < P; ++b) {
    char buf[16];
    std::snprintf(buf, sizeof buf, " %5s", ("r" + std::to_string(b)).c_str());
    s << buf;
  }
  s << '\n';
  for (int a = 0; a < P; ++a) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%-7s", ("r" + std::to_string(a)).c_str());
    s << buf;
    for (int b = 0; b < P; ++b) {
      std::snprintf(buf, sizeof buf, " %5s", t.path_class(a, b).to_string().c_str());
      s << buf;
    }
    s << '\n';
  }
  s << "X = same device, NV# = NVLink (# links), PIX = one PCIe switch, PXB = several switches, "
       "PHB = through a host bridge, NODE = within a NUMA node, SYS = across sockets, NET = "
       "across hosts\n";
  return s.str();
}

std::string rounds_text(const Topology& t, const Schedule& s) {
  std::ostringstream o;
  const Plan& p = s.plan;
  int folds = 0;
  for (const auto& rp : p.rank) folds += rp.fold == RankPlan::Fold::send;
  if (folds) {
    o << "fold:";
    for (int r = 0; r < p.ranks; ++r) {
      if (p.rank[r].fold == RankPlan::Fold::send) {
        o << "  " << r << "->" << p.rank[r].fold_peer << " ("
          << t.path_class(r, p.rank[r].fold_peer).to_string() << ")";
      }
    }
    o << '\n';
  }
  for (std::size_t i = 0; i < s.rounds.size(); ++i) {
    const auto& ri = s.rounds[i];
    o << "round " << i + 1 << " (k=" << p.k[i] << ", worst " << ri.worst.to_string() << "):";
    for (const auto& g : ri.groups) {
      o << "  [" << join_ints(g.ranks, " ") << "] " << g.worst.to_string() << " under "
        << node_name(t, g.lca);
    }
    o << '\n';
  }
  return o.str();
}

std::string traffic_text(const Topology& t, const Traffic& tr) {
  std::ostringstream o;
  const auto nodes = interior_nodes(t);
  std::size_t w = 8;
  for (int n : nodes) w = std::max(w, node_name(t, n).size() + 2 * t.depth(n));
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-*s", static_cast<int>(w), "bytes through");
  o << buf;
  for (const auto& st : tr.steps) {
    std::snprintf(buf, sizeof buf, " %12s", st.name.c_str());
    o << buf;
  }
  o << "        total\n";
  for (int n : nodes) {
    const std::string label = std::string(2 * t.depth(n), ' ') + node_name(t, n);
    std::snprintf(buf, sizeof buf, "%-*s", static_cast<int>(w), label.c_str());
    o << buf;
    for (const auto& st : tr.steps) {
      std::snprintf(buf, sizeof buf, " %12s", human_bytes(st.through[n]).c_str());
      o << buf;
    }
    std::snprintf(buf, sizeof buf, " %12s\n", human_bytes(tr.through(n)).c_str());
    o << buf;
  }
  std::snprintf(buf, sizeof buf, "%-*s", static_cast<int>(w), "max flows on a link");
  o << buf;
  for (const auto& st : tr.steps) {
    std::snprintf(buf, sizeof buf, " %12d", st.max_flows);
    o << buf;
  }
  o << "\n";
  double nv = 0;
  for (const auto& st : tr.steps) {
    for (const auto& f : st.flows) nv += f.nvlink ? f.bytes : 0;
  }
  o << "host bridges (IOH): " << human_bytes(tr.through_kind(t, NodeKind::hostbridge))
    << ", switches: " << human_bytes(tr.through_kind(t, NodeKind::pcie_switch))
    << ", across hosts (NET): " << human_bytes(tr.through_kind(t, NodeKind::net))
    << ", over NVLink: " << human_bytes(nv) << ", all messages: " << human_bytes(tr.total_bytes())
    << "\n";
  return o.str();
}

nlohmann::json tiers_json(const Topology& t, const Traffic& tr) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& tier : link_tiers(t, tr)) {
    out.push_back({{"tier", tier.name}, {"bytes", tier.bytes}, {"cost", tier.cost}});
  }
  return out;
}

nlohmann::json traffic_json(const Topology& t, const Traffic& tr) {
  using nlohmann::json;
  json steps = json::array();
  for (const auto& st : tr.steps) {
    json flows = json::array(), links = json::array(), through = json::array(), nvl = json::array();
    for (const auto& f : st.flows) {
      flows.push_back({{"from", f.from}, {"to", f.to}, {"bytes", f.bytes}, {"nvlink", f.nvlink}});
    }
    for (const auto& n : t.nodes) {
      const auto &u = st.up[n.id], &d = st.down[n.id];
      if (u.flows || d.flows) {
        links.push_back({{"node", n.id},
                         {"name", node_name(t, n.id)},
                         {"up_bytes", u.bytes},
                         {"up_flows", u.flows},
                         {"down_bytes", d.bytes},
                         {"down_flows", d.flows}});
      }
      if (st.through[n.id] > 0) {
        through.push_back(
            {{"node", n.id}, {"name", node_name(t, n.id)}, {"bytes", st.through[n.id]}});
      }
    }
    for (std::size_t i = 0; i < t.nvlinks.size(); ++i) {
      const auto &ab = st.nvlink_ab[i], &ba = st.nvlink_ba[i];
      if (ab.flows || ba.flows) {
        nvl.push_back({{"a", t.nvlinks[i].a},
                       {"b", t.nvlinks[i].b},
                       {"ab_bytes", ab.bytes},
                       {"ab_flows", ab.flows},
                       {"ba_bytes", ba.bytes},
                       {"ba_flows", ba.flows}});
      }
    }
    steps.push_back({{"name", st.name},
                     {"max_flows", st.max_flows},
                     {"flows", flows},
                     {"links", links},
                     {"nvlinks", nvl},
                     {"through", through}});
  }
  json totals = json::array();
  for (int n : interior_nodes(t)) {
    totals.push_back({{"node", n},
                      {"name", node_name(t, n)},
                      {"kind", std::string(to_string(t.node(n).kind))},
                      {"bytes", tr.through(n)}});
  }
  return {{"steps", steps},
          {"through", totals},
          {"hostbridge_bytes", tr.through_kind(t, NodeKind::hostbridge)},
          {"switch_bytes", tr.through_kind(t, NodeKind::pcie_switch)},
          {"net_bytes", tr.through_kind(t, NodeKind::net)},
          {"total_bytes", tr.total_bytes()},
          {"tiers", tiers_json(t, tr)},
          {"max_flows", tr.max_flows()}};
}

nlohmann::json topology_json(const Topology& t) {
  using nlohmann::json;
  std::vector<std::vector<int>> on(t.nodes.size());
  for (int r = 0; r < t.ranks(); ++r) on[t.rank_node[r]].push_back(r);
  json nodes = json::array();
  for (const auto& n : t.nodes) {
    json j = {{"id", n.id}, {"kind", std::string(to_string(n.kind))}, {"parent", n.parent}};
    if (!n.name.empty()) j["name"] = n.name;
    if (!n.busid.empty()) j["busid"] = n.busid;
    if (n.os_index >= 0) j["os_index"] = n.os_index;
    if (n.link_gbs > 0) j["link_gbs"] = n.link_gbs;
    if (!on[n.id].empty()) j["ranks"] = on[n.id];
    nodes.push_back(std::move(j));
  }
  json nv = json::array();
  for (const auto& l : t.nvlinks) {
    nv.push_back({{"a", l.a}, {"b", l.b}, {"bandwidth_mbs", l.bandwidth_mbs}, {"links", l.links}});
  }
  json classes = json::array();
  for (int a = 0; a < t.ranks(); ++a) {
    json row = json::array();
    for (int b = 0; b < t.ranks(); ++b) row.push_back(t.path_class(a, b).to_string());
    classes.push_back(std::move(row));
  }
  return {{"nodes", nodes},
          {"nvlinks", nv},
          {"rank_node", t.rank_node},
          {"path_classes", classes},
          {"text", t.to_text()}};
}

int run_topo(const TopoFlags& f) {
  MPI_Comm comm = MPI_COMM_WORLD;
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);

  TopologyConfig cfg;
  std::string source;
  Topology topo;
  bool text_file = false;
  agree(comm, [&] {
    cfg = TopologyConfig::from(Config::environment());
    if (!f.topology.empty()) cfg.xml_file = f.topology;
    if (f.virtual_hosts >= 0) cfg.virtual_hosts = f.virtual_hosts;
    if (f.ranks < 0) throw Error("--ranks must be positive");
    if (!cfg.xml_file.empty()) {
      const std::string head = read_file(cfg.xml_file).substr(0, 64);
      text_file = head.rfind("numacomp-topology", 0) == 0;
    }
  });
  source = cfg.xml_file.empty() ? "this machine" : cfg.xml_file;
  if (text_file) {
    // A topology saved with --save, ranks included: replay it as it is.
    agree(comm, [&] {
      topo = Topology::from_text(read_file(cfg.xml_file));
      if (f.ranks > 0 && f.ranks != topo.ranks()) {
        throw Error("--ranks " + std::to_string(f.ranks) + " but " + cfg.xml_file + " places " +
                    std::to_string(topo.ranks()) + " ranks");
      }
    });
  } else if (f.ranks > 0) {
    agree(comm, [&] {
      const Topology machine =
          cfg.xml_file.empty() ? load_machine_hwloc() : load_machine_xml(cfg.xml_file);
      topo = plan_placement(machine, f.ranks, std::max(1, cfg.virtual_hosts));
    });
  } else {
    topo = discover_topology(comm, cfg);
  }

  Schedule sched;
  int bpp = 0;
  agree(comm, [&] {
    const int P = topo.ranks();
    if (f.width < 1 || f.height < 1) throw Error("--width and --height must be positive");
    const Mode mode = parse_mode(f.mode);
    bpp = f.bytes_per_pixel > 0
              ? f.bytes_per_pixel
              : static_cast<int>(bytes_per_pixel(parse_color_format(f.precision))) +
                    (mode == Mode::z ? 4 : 0);
    ScheduleRequest req;
    req.strategy = Strategy::parse(f.strategy);
    req.ordered = mode == Mode::over;
    if (!f.order.empty()) {
      if (!req.ordered)
        throw Error("--order is for --mode over (z mode composites in locality order)");
      req.visibility_order = parse_order(f.order, P);
    }
    req.pixels = f.width * f.height;
    req.traffic.bytes_per_pixel = bpp;
    req.traffic.active = parse_active(f.active, P);
    req.traffic.gather = f.gather;
    sched = make_schedule(topo, req);
    if (rank == 0 && !f.save.empty()) {
      std::ofstream out(f.save);
      out << topo.to_text();
      if (!out) throw Error("cannot write --save file '" + f.save + "'");
    }
  });
  if (rank != 0) return 0;

  const int hosts = static_cast<int>(topo.hosts().size());
  if (f.json) {
    nlohmann::json j = {{"source", source},
                        {"config", cfg.to_string()},
                        {"ranks", topo.ranks()},
                        {"hosts", hosts},
                        {"topology", topology_json(topo)},
                        {"schedule",
                         {{"mode", f.mode},
                          {"strategy", f.strategy},
                          {"k", sched.k},
                          {"order", sched.order},
                          {"locality_order", sched.locality},
                          {"explanation", sched.explanation},
                          {"plan", sched.plan.to_text()}}},
                        {"image",
                         {{"width", f.width},
                          {"height", f.height},
                          {"pixels", f.width * f.height},
                          {"bytes_per_pixel", bpp}}},
                        {"traffic", traffic_json(topo, sched.traffic)}};
    nlohmann::json rounds = nlohmann::json::array();
    for (std::size_t i = 0; i < sched.rounds.size(); ++i) {
      nlohmann::json groups = nlohmann::json::array();
      for (const auto& g : sched.rounds[i].groups) {
        groups.push_back({{"ranks", g.ranks},
                          {"lca", g.lca},
                          {"lca_name", node_name(topo, g.lca)},
                          {"class", g.worst.to_string()}});
      }
      rounds.push_back({{"round", i + 1},
                        {"k", sched.k[i]},
                        {"worst", sched.rounds[i].worst.to_string()},
                        {"groups", groups}});
    }
    j["schedule"]["rounds"] = rounds;
    if (sched.order_kept_for_visibility) {
      j["locality_comparison"] = {{"order", sched.locality},
                                  {"k", sched.locality_k},
                                  {"traffic", traffic_json(topo, sched.locality_traffic)}};
    }
    std::cout << j.dump(2) << '\n';
    return 0;
  }

  int gpu_ranks = 0;
  for (int r = 0; r < topo.ranks(); ++r)
    gpu_ranks += topo.node(topo.rank_node[r]).kind == NodeKind::gpu;
  std::cout << "Topology of " << source << ": " << topo.ranks() << " rank"
            << (topo.ranks() == 1 ? "" : "s") << " on " << hosts << " host"
            << (hosts == 1 ? "" : "s") << ", " << gpu_ranks << " of them on GPUs ("
            << cfg.to_string() << ")\n\n"
            << topo.tree_text() << "\nPath classes between ranks\n"
            << path_matrix_text(topo) << "\nSchedule for " << f.width << "x" << f.height
            << " pixels, " << bpp << " bytes per pixel, strategy " << f.strategy << "\n"
            << sched.explanation << "\n\n"
            << rounds_text(topo, sched) << "\nSimulated traffic\n"
            << traffic_text(topo, sched.traffic);
  if (sched.order_kept_for_visibility) {
    std::cout << "\nFor comparison, locality order [" << join_ints(sched.locality) << "] with k = ["
              << join_ints(sched.locality_k) << "]\n"
              << traffic_text(topo, sched.locality_traffic);
  }
  return 0;
}

}  // namespace

Command register_topo(CLI::App& app) {
  auto f = std::make_shared<TopoFlags>();
  auto* cmd = app.add_subcommand(
      "topo",
      "Show the topology (tree, path classes), the bottom-up radix-k schedule numacomp uses on it "
      "and the simulated bytes through every PCIe switch and host bridge");
  cmd->add_option("--topology", f->topology,
                  "Plan for this machine instead: an hwloc XML file (lstopo --of xml), or a "
                  "topology saved with --save (default: NUMACOMP_TOPOLOGY, else this machine)");
  cmd->add_option("--ranks", f->ranks,
                  "Plan for this many ranks placed GPUs first, then CPU ranks round-robin over "
                  "NUMA nodes (default: this job's ranks, placed where they run)");
  cmd->add_option("--virtual-hosts", f->virtual_hosts,
                  "Split the ranks into this many hosts (default: NUMACOMP_VIRTUAL_HOSTS)");
  cmd->add_option("--strategy", f->strategy, "auto, bswap, direct, root or radixk:K1,K2,...")
      ->capture_default_str();
  cmd->add_option("--mode", f->mode,
                  "z (order free: locality order) or over (visibility order kept)")
      ->check(CLI::IsMember({"z", "over"}))
      ->capture_default_str();
  cmd->add_option("--order", f->order, "Visibility order for --mode over, e.g. 3,1,0,2");
  cmd->add_option("--width", f->width, "Image width in pixels")->capture_default_str();
  cmd->add_option("--height", f->height, "Image height in pixels")->capture_default_str();
  cmd->add_option("--precision", f->precision, "rgba8, rgba16f or rgba32f (bytes per pixel)")
      ->check(CLI::IsMember({"rgba8", "rgba16f", "rgba32f"}))
      ->capture_default_str();
  cmd->add_option(
      "--bytes-per-pixel", f->bytes_per_pixel,
      "Override the bytes each pixel costs (default: colour, plus 4 for depth in z mode)");
  cmd->add_option("--active", f->active,
                  "Fraction of active pixels, one for all ranks or one per rank (0.3 or "
                  "0.5,0.2,...); default 1");
  cmd->add_flag("--gather", f->gather, "Include gathering the result on rank 0");
  cmd->add_flag("--json", f->json, "Print everything as JSON");
  cmd->add_option("--save", f->save,
                  "Write the topology (ranks placed) as numacomp text to this file");
  return [f] { return run_topo(*f); };
}

}  // namespace numacomp::apps
