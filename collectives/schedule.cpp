#include "collectives/schedule.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <sstream>

#include "runtime/error.hpp"

namespace numacomp {

std::string human_bytes(double b) {
  const char* unit[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (b >= 1024 && u < 4) b /= 1024, ++u;
  std::ostringstream s;
  s.precision(u == 0 ? 0 : 2);
  s << std::fixed << b << ' ' << unit[u];
  return s.str();
}

namespace {

// Routes flows over the tree (or an NVLink) and accumulates one step's loads.
class Router {
 public:
  explicit Router(const Topology& t) : t_(t) {}

  TrafficStep start(std::string name) const {
    TrafficStep s;
    s.name = std::move(name);
    s.up.assign(t_.nodes.size(), {});
    s.down.assign(t_.nodes.size(), {});
    s.nvlink_ab.assign(t_.nvlinks.size(), {});
    s.nvlink_ba.assign(t_.nvlinks.size(), {});
    s.nvport_out.assign(t_.nodes.size(), {});
    s.nvport_in.assign(t_.nodes.size(), {});
    s.through.assign(t_.nodes.size(), 0.0);
    return s;
  }

  void route(TrafficStep& s, int from, int to, double bytes) const {
    Flow f{from, to, bytes, false};
    const int a = t_.rank_node[from], b = t_.rank_node[to];
    if (a != b) {
      const NvLink* nv = t_.nodes[a].kind == NodeKind::gpu && t_.nodes[b].kind == NodeKind::gpu
                             ? t_.nvlink(a, b)
                             : nullptr;
      if (nv) {
        f.nvlink = true;
        const auto i = static_cast<std::size_t>(nv - t_.nvlinks.data());
        LinkLoad& l = a == nv->a ? s.nvlink_ab[i] : s.nvlink_ba[i];
        l.bytes += bytes;
        ++l.flows;
        s.nvport_out[a].bytes += bytes;
        ++s.nvport_out[a].flows;
        s.nvport_in[b].bytes += bytes;
        ++s.nvport_in[b].flows;
      } else {
        const int top = t_.lca(a, b);
        for (int n = a; n != top; n = t_.nodes[n].parent) {
          s.up[n].bytes += bytes;
          ++s.up[n].flows;
          if (n != a) s.through[n] += bytes;
        }
        for (int n = b; n != top; n = t_.nodes[n].parent) {
          s.down[n].bytes += bytes;
          ++s.down[n].flows;
          if (n != b) s.through[n] += bytes;
        }
        s.through[top] += bytes;  // a != b, so the turning point is never an endpoint
      }
    }
    s.flows.push_back(f);
  }

  static void finish(TrafficStep& s) {
    int m = 0;
    for (const auto* v :
         {&s.up, &s.down, &s.nvlink_ab, &s.nvlink_ba, &s.nvport_out, &s.nvport_in}) {
      for (const auto& l : *v) m = std::max(m, l.flows);
    }
    s.max_flows = m;
  }

 private:
  const Topology& t_;
};

double combine(double a, double b) {
  return 1.0 - (1.0 - a) * (1.0 - b);
}

int class_rank(const PathClass& c) {
  return static_cast<int>(c.kind);
}

// Every ordered factorisation of n into factors 2..max_factor, binary-swap-like (small factors
// first) first.
void factorisations(int n, int max_factor, std::vector<int>& prefix,
                    std::vector<std::vector<int>>& out, std::size_t cap) {
  if (out.size() >= cap) return;
  if (n == 1) {
    if (!prefix.empty()) out.push_back(prefix);
    return;
  }
  for (int f = 2; f <= std::min(n, max_factor); ++f) {
    if (n % f) continue;
    prefix.push_back(f);
    factorisations(n / f, max_factor, prefix, out, cap);
    prefix.pop_back();
    if (out.size() >= cap) return;
  }
}

struct Cost {
  std::vector<double> levels;
  long long contention = 0;
  int rounds = 0;
  std::vector<int> k;

  bool operator<(const Cost& o) const {
    if (levels != o.levels) return levels < o.levels;
    if (contention != o.contention) return contention < o.contention;
    if (rounds != o.rounds) return rounds < o.rounds;
    return k < o.k;
  }
};

void check_ranks(const Topology& t, int ranks) {
  if (ranks < 1) throw Error("need at least one rank, got " + std::to_string(ranks));
  if (t.ranks() != ranks) {
    throw Error("the topology places " + std::to_string(t.ranks()) +
                " ranks but the schedule is for " + std::to_string(ranks));
  }
}

}  // namespace

// --- Traffic
// ----------------------------------------------------------------------------------------

double Traffic::through(int node) const {
  double s = 0;
  for (const auto& st : steps) s += st.through.at(node);
  return s;
}

double Traffic::through_kind(const Topology& t, NodeKind kind) const {
  double s = 0;
  for (const auto& n : t.nodes) {
    if (n.kind == kind) s += through(n.id);
  }
  return s;
}

double Traffic::up(int node) const {
  double s = 0;
  for (const auto& st : steps) s += st.up.at(node).bytes;
  return s;
}

double Traffic::down(int node) const {
  double s = 0;
  for (const auto& st : steps) s += st.down.at(node).bytes;
  return s;
}

double Traffic::total_bytes() const {
  double s = 0;
  for (const auto& st : steps) {
    for (const auto& f : st.flows) s += f.bytes;
  }
  return s;
}

int Traffic::max_flows() const {
  int m = 0;
  for (const auto& st : steps) m = std::max(m, st.max_flows);
  return m;
}

Traffic simulate_traffic(const Topology& t, const Plan& plan, const TrafficOptions& opts) {
  check_ranks(t, plan.ranks);
  if (opts.bytes_per_pixel < 0) throw Error("bytes per pixel must not be negative");
  const int P = plan.ranks;
  if (!opts.active.empty() && static_cast<int>(opts.active.size()) != P) {
    throw Error("active pixel fractions: got " + std::to_string(opts.active.size()) + " for " +
                std::to_string(P) + " ranks");
  }
  if (opts.gather && (opts.root < 0 || opts.root >= P)) {
    throw Error("gather root " + std::to_string(opts.root) + " is not a rank");
  }
  std::vector<double> density(P, 1.0);
  for (int r = 0; r < P && !opts.active.empty(); ++r) {
    const double a = opts.active[r];
    if (!(a >= 0.0 && a <= 1.0)) {
      throw Error("active pixel fraction of rank " + std::to_string(r) + " must be in [0, 1]");
    }
    density[r] = a;
  }
  const double bpp = opts.bytes_per_pixel;
  const Router router(t);
  Traffic out;

  // Fold: the back partner of each folded pair sends its whole image to the front one.
  bool any_fold = false;
  for (const auto& rp : plan.rank) any_fold |= rp.fold == RankPlan::Fold::send;
  if (any_fold) {
    TrafficStep s = router.start("fold");
    std::vector<double> next = density;
    for (int r = 0; r < P; ++r) {
      const auto& rp = plan.rank[r];
      if (rp.fold != RankPlan::Fold::send) continue;
      router.route(s, r, rp.fold_peer, static_cast<double>(plan.pixels) * bpp * density[r]);
      next[rp.fold_peer] = combine(next[rp.fold_peer], density[r]);
    }
    density = next;
    Router::finish(s);
    out.steps.push_back(std::move(s));
  }

  // Rounds: every member sends piece d of its range to member d and keeps its own piece.
  for (int i = 0; i < plan.rounds(); ++i) {
    TrafficStep s = router.start("round " + std::to_string(i + 1));
    std::vector<double> next = density;
    for (int r = 0; r < P; ++r) {
      const auto& rounds = plan.rank[r].rounds;
      if (static_cast<int>(rounds.size()) <= i) continue;
      const Round& rd = rounds[i];
      double empty = 1.0;
      for (std::size_t d = 0; d < rd.group.size(); ++d) {
        const int m = rd.group[d];
        empty *= 1.0 - density[m];
        if (m == r) continue;
        router.route(s, r, m, static_cast<double>(rd.pieces[d].size()) * bpp * density[r]);
      }
      next[r] = 1.0 - empty;
    }
    density = next;
    Router::finish(s);
    out.steps.push_back(std::move(s));
  }

  if (opts.gather) {
    TrafficStep s = router.start("gather");
    for (int r = 0; r < P; ++r) {
      const Range res = plan.rank[r].result;
      if (r == opts.root || res.empty()) continue;
      router.route(s, r, opts.root, static_cast<double>(res.size()) * bpp * density[r]);
    }
    Router::finish(s);
    out.steps.push_back(std::move(s));
  }
  return out;
}

std::vector<LinkTier> link_tiers(const Topology& t, const Traffic& traffic) {
  // Tier of the link from n to its parent p: (category of p, depth of p); categories ordered from
  // the network down, depths from the root down.
  auto category = [](NodeKind k) {
    switch (k) {
      case NodeKind::net:
        return 0;
      case NodeKind::host:
        return 1;
      case NodeKind::package:
        return 2;
      case NodeKind::numa:
        return 3;
      case NodeKind::hostbridge:
        return 4;
      default:
        return 5;  // switch (gpu and cpu nodes have no children)
    }
  };
  std::vector<int> depth(t.nodes.size(), 0);
  std::map<std::pair<int, int>, int> index;
  for (const auto& n : t.nodes) {
    if (n.parent < 0) continue;
    depth[n.id] = depth[n.parent] + 1;  // preorder: parents come first
    index.emplace(std::pair{category(t.nodes[n.parent].kind), depth[n.parent]}, 0);
  }
  std::vector<LinkTier> out;
  for (auto& [key, i] : index) {
    i = static_cast<int>(out.size());
    LinkTier tier;
    tier.name = key.first == 5 ? "switch@" + std::to_string(key.second)
                               : std::string(to_string(static_cast<NodeKind>(key.first)));
    out.push_back(tier);
  }
  const bool nv = !t.nvlinks.empty();
  if (nv) out.push_back(LinkTier{"nvlink", 0, 0});
  std::vector<int> tier_of(t.nodes.size(), -1);
  for (const auto& n : t.nodes) {
    if (n.parent >= 0)
      tier_of[n.id] = index.at({category(t.nodes[n.parent].kind), depth[n.parent]});
  }
  for (const auto& st : traffic.steps) {
    std::vector<double> busiest(out.size(), 0.0);
    for (const auto& n : t.nodes) {
      if (n.parent < 0) continue;
      const int i = tier_of[n.id];
      out[i].bytes += st.up[n.id].bytes + st.down[n.id].bytes;
      busiest[i] = std::max({busiest[i], st.up[n.id].bytes, st.down[n.id].bytes});
    }
    if (nv) {
      for (std::size_t i = 0; i < t.nvlinks.size(); ++i) {
        out.back().bytes += st.nvlink_ab[i].bytes + st.nvlink_ba[i].bytes;
      }
      for (const auto& n : t.nodes) {
        busiest.back() =
            std::max({busiest.back(), st.nvport_out[n.id].bytes, st.nvport_in[n.id].bytes});
      }
    }
    for (std::size_t i = 0; i < out.size(); ++i) out[i].cost += busiest[i];
  }
  return out;
}

// --- locality
// --------------------------------------------------------------------------------------

std::vector<int> locality_order(const Topology& t) {
  std::vector<int> order(t.ranks());
  std::iota(order.begin(), order.end(), 0);
  // Node ids are depth-first preorder, so leaves left to right are increasing ids.
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return t.rank_node[a] < t.rank_node[b]; });
  return order;
}

std::vector<int> choose_k_bottom_up(const Topology& t, const std::vector<int>& order_in,
                                    int ranks) {
  check_ranks(t, ranks);
  if (ranks == 1) return {};
  const std::vector<int> order = order_in.empty() ? identity_order(ranks) : order_in;
  // Pixels divisible by every product of small factors, so piece sizes are exact and costs of
  // different k-vectors compare without rounding noise.
  const std::int64_t N = 4096LL * 81 * 25 * 49 * 11 * 13;
  // Keep the search within a few million routed hops however large P is.
  const double hops = static_cast<double>(ranks) * std::log2(ranks + 1.0) * 8.0;
  const std::size_t cap = std::max<std::size_t>(8, static_cast<std::size_t>(4e6 / hops));

  std::vector<int> targets{ranks};
  int pow2 = 1;
  while (pow2 * 2 <= ranks) pow2 *= 2;
  if (pow2 != ranks && 2 * pow2 >= ranks) targets.push_back(pow2);
  for (int p = ranks - 1; 2 * p >= ranks; --p) {
    if (p != pow2) targets.push_back(p);
  }
  std::vector<std::vector<int>> cands;
  for (int p : targets) {
    std::vector<int> prefix;
    factorisations(p, 16, prefix, cands, cap);
    if (cands.size() >= cap) break;
  }
  if (cands.empty()) cands.push_back({ranks});  // a prime above 16: direct send

  TrafficOptions opts;
  opts.bytes_per_pixel = 1;
  bool have = false;
  Cost best;
  for (const auto& k : cands) {
    const Plan plan = make_plan(ranks, k, order, N);
    const Traffic tr = simulate_traffic(t, plan, opts);
    Cost c;
    for (const auto& tier : link_tiers(t, tr)) c.levels.push_back(tier.cost);
    for (const auto& s : tr.steps) c.contention += s.max_flows;
    c.rounds = static_cast<int>(tr.steps.size());
    c.k = k;
    if (!have || c < best) {
      best = std::move(c);
      have = true;
    }
  }
  return best.k;
}

std::vector<RoundInfo> analyze_groups(const Topology& t, const Plan& plan) {
  check_ranks(t, plan.ranks);
  std::vector<RoundInfo> out(plan.rounds());
  for (int i = 0; i < plan.rounds(); ++i) {
    std::map<int, GroupInfo> groups;  // keyed by the group's smallest rank
    for (int r = 0; r < plan.ranks; ++r) {
      const auto& rounds = plan.rank[r].rounds;
      if (static_cast<int>(rounds.size()) <= i) continue;
      const auto& g = rounds[i].group;
      const int key = *std::min_element(g.begin(), g.end());
      if (groups.count(key)) continue;
      GroupInfo gi;
      gi.ranks = g;
      gi.lca = t.rank_node[g[0]];
      for (int m : g) gi.lca = t.lca(gi.lca, t.rank_node[m]);
      for (std::size_t a = 0; a < g.size(); ++a) {
        for (std::size_t b = a + 1; b < g.size(); ++b) {
          const PathClass c = t.path_class(g[a], g[b]);
          if (class_rank(c) > class_rank(gi.worst) ||
              (c.kind == gi.worst.kind && c.kind == PathClass::nvlink &&
               c.nvlinks < gi.worst.nvlinks)) {
            gi.worst = c;
          }
        }
      }
      groups.emplace(key, std::move(gi));
    }
    for (auto& [key, gi] : groups) {
      if (class_rank(gi.worst) > class_rank(out[i].worst)) out[i].worst = gi.worst;
      out[i].groups.push_back(std::move(gi));
    }
  }
  return out;
}

// --- schedule
// ------------------------------------------------------------------------------------------

Schedule make_schedule(const Topology& t, const ScheduleRequest& req) {
  const int P = t.ranks();
  check_ranks(t, P);
  if (req.pixels < 0) throw Error("pixel count must not be negative");
  Schedule s;
  s.locality = locality_order(t);
  if (req.ordered) {
    s.order = req.visibility_order.empty() ? identity_order(P) : req.visibility_order;
  } else {
    s.order = s.locality;
  }
  const bool automatic = req.strategy.kind == Strategy::Kind::automatic;
  s.k = automatic ? choose_k_bottom_up(t, s.order, P) : resolve_k(req.strategy, P);
  s.plan = automatic ? make_plan(P, s.k, s.order, req.pixels)
                     : plan_for(req.strategy, P, s.order, req.pixels, req.traffic.root);
  s.plan.validate();
  s.traffic = simulate_traffic(t, s.plan, req.traffic);
  s.rounds = analyze_groups(t, s.plan);

  std::ostringstream why;
  why << (req.ordered
              ? "Ordered blending: ranks composite in visibility order [" + join_ints(s.order) + "]"
              : "Depth compositing: ranks composite in locality order [" + join_ints(s.order) +
                    "] (the leaves of the tree, left to right)");
  why << "; k = [" << join_ints(s.k) << "] "
      << (automatic ? "chosen bottom-up (least time on the busiest link of each tier, from the "
                      "network and the host bridges down to the switches, then least contention)"
                    : "from --strategy " + req.strategy.to_string())
      << ".";
  if (req.ordered && s.order != s.locality) {
    s.order_kept_for_visibility = true;
    s.locality_k = automatic ? choose_k_bottom_up(t, s.locality, P) : s.k;
    const Plan lp = automatic ? make_plan(P, s.locality_k, s.locality, req.pixels)
                              : plan_for(req.strategy, P, s.locality, req.pixels, req.traffic.root);
    s.locality_traffic = simulate_traffic(t, lp, req.traffic);
    const double ioh = s.traffic.through_kind(t, NodeKind::hostbridge);
    const double ioh_l = s.locality_traffic.through_kind(t, NodeKind::hostbridge);
    const double net = s.traffic.through_kind(t, NodeKind::net);
    const double net_l = s.locality_traffic.through_kind(t, NodeKind::net);
    why << " The visibility order differs from the locality order [" << join_ints(s.locality)
        << "]; it is kept because over-blending needs contiguous runs of it. Cost: "
        << human_bytes(ioh) << " through host bridges (IOH) instead of " << human_bytes(ioh_l);
    if (net > 0 || net_l > 0)
      why << ", " << human_bytes(net) << " across hosts instead of " << human_bytes(net_l);
    why << " in locality order.";
  }
  s.explanation = why.str();
  return s;
}

}  // namespace numacomp
