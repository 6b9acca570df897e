#include "collectives/plan.hpp"

#include <algorithm>
#include <charconv>
#include <limits>
#include <numeric>
#include <sstream>

#include "runtime/error.hpp"

namespace numacomp {

namespace {

std::vector<int> parse_int_list(std::string_view s, const std::string& what) {
  std::vector<int> out;
  std::size_t pos = 0;
  while (pos <= s.size()) {
    const std::size_t comma = std::min(s.find(',', pos), s.size());
    const std::string_view tok = s.substr(pos, comma - pos);
    int v = 0;
    const auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
    if (tok.empty() || ec != std::errc() || p != tok.data() + tok.size())
      throw Error("invalid " + what + " '" + std::string(s) + "': '" + std::string(tok) +
                  "' is not an integer");
    out.push_back(v);
    pos = comma + 1;
  }
  return out;
}

// The product of k, which never overflows: past the largest int (more than any rank count) it
// stops there, as it does at a factor below 1 (no plan's k has one).
long long product(const std::vector<int>& k) {
  constexpr long long kCap = std::numeric_limits<int>::max();
  long long p = 1;
  for (int x : k) {
    if (x < 1) return x;
    p = std::min(p * x, kCap + 1);
  }
  return p;
}

// For messages: the product, or that it is beyond any rank count.
std::string product_text(const std::vector<int>& k) {
  const long long p = product(k);
  return p > std::numeric_limits<int>::max()
             ? "more than " + std::to_string(std::numeric_limits<int>::max())
             : std::to_string(p);
}

bool is_power_of_two(int p) {
  return p > 0 && (p & (p - 1)) == 0;
}

std::vector<int> binary_swap_k(int ranks) {
  std::vector<int> k;
  for (int p = 1; p * 2 <= ranks; p *= 2) k.push_back(2);
  return k;
}

}  // namespace

std::string join_ints(const std::vector<int>& v, std::string_view sep) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) s += sep;
    s += std::to_string(v[i]);
  }
  return s;
}

Strategy Strategy::parse(std::string_view s) {
  Strategy st;
  if (s == "auto") return st;
  if (s == "bswap") {
    st.kind = Kind::bswap;
    return st;
  }
  if (s == "direct") {
    st.kind = Kind::direct;
    return st;
  }
  if (s == "root") {
    st.kind = Kind::root;
    return st;
  }
  constexpr std::string_view prefix = "radixk:";
  if (s.substr(0, prefix.size()) == prefix) {
    st.kind = Kind::radixk;
    st.k = parse_int_list(s.substr(prefix.size()), "radix-k vector");
    for (int k : st.k)
      if (k < 2)
        throw Error("invalid radix-k vector '" + std::string(s) + "': every k must be at least 2");
    return st;
  }
  throw Error("unknown strategy '" + std::string(s) +
              "' (expected auto, bswap, direct, root or radixk:K1,K2,...)");
}

std::string Strategy::to_string() const {
  switch (kind) {
    case Kind::automatic:
      return "auto";
    case Kind::bswap:
      return "bswap";
    case Kind::direct:
      return "direct";
    case Kind::root:
      return "root";
    case Kind::radixk:
      return "radixk:" + join_ints(k);
  }
  return "invalid";
}

std::vector<int> resolve_k(const Strategy& s, int ranks) {
  if (ranks < 1) throw Error("need at least one rank, got " + std::to_string(ranks));
  switch (s.kind) {
    case Strategy::Kind::direct:
    case Strategy::Kind::root:
      return ranks == 1 ? std::vector<int>{} : std::vector<int>{ranks};
    case Strategy::Kind::bswap:
      return binary_swap_k(ranks);
    case Strategy::Kind::radixk: {
      for (int k : s.k)
        if (k < 2)
          throw Error("invalid radix-k vector [" + join_ints(s.k) +
                      "]: every k must be at least 2");
      if (product(s.k) != ranks)
        throw Error("radix-k vector [" + join_ints(s.k) + "] multiplies to " + product_text(s.k) +
                    " but there are " + std::to_string(ranks) +
                    " ranks; the product must equal the rank count");
      return s.k;
    }
    case Strategy::Kind::automatic: {
      // Binary swap for powers of two (the seed paper's Theorem 1: optimal on a PCIe tree).
      // Otherwise radix-k over the prime factors, smallest first, while they stay small; a large
      // prime factor would make one round a wide direct send, so fold to binary swap instead. With
      // locality, the topology's cost model picks k instead (collectives/schedule.hpp).
      if (is_power_of_two(ranks)) return binary_swap_k(ranks);
      std::vector<int> f;
      int n = ranks;
      for (int p = 2; p * p <= n; ++p)
        while (n % p == 0) {
          f.push_back(p);
          n /= p;
        }
      if (n > 1) f.push_back(n);
      if (f.back() <= 8) return f;
      return binary_swap_k(ranks);
    }
  }
  throw Error("invalid strategy");
}

std::vector<int> identity_order(int n) {
  std::vector<int> o(static_cast<std::size_t>(n));
  std::iota(o.begin(), o.end(), 0);
  return o;
}

namespace {

void check_order(const std::vector<int>& order, int ranks) {
  if (static_cast<int>(order.size()) != ranks)
    throw Error("visibility order [" + join_ints(order) + "] has " + std::to_string(order.size()) +
                " entries but there are " + std::to_string(ranks) + " ranks");
  std::vector<char> seen(static_cast<std::size_t>(ranks), 0);
  for (int r : order) {
    if (r < 0 || r >= ranks)
      throw Error("visibility order [" + join_ints(order) + "] names rank " + std::to_string(r) +
                  ", outside 0.." + std::to_string(ranks - 1));
    if (seen[static_cast<std::size_t>(r)]++)
      throw Error("visibility order [" + join_ints(order) + "] names rank " + std::to_string(r) +
                  " twice");
  }
}

}  // namespace

std::vector<int> parse_order(std::string_view s, int ranks) {
  std::vector<int> o = parse_int_list(s, "visibility order");
  check_order(o, ranks);
  return o;
}

std::vector<Range> split_range(Range r, int k) {
  std::vector<Range> out(static_cast<std::size_t>(k));
  const std::int64_t n = std::max<std::int64_t>(r.size(), 0), q = n / k, extra = n % k;
  std::int64_t b = r.begin;
  for (int d = 0; d < k; ++d) {
    const std::int64_t len = q + (d < extra ? 1 : 0);
    out[static_cast<std::size_t>(d)] = {b, b + len};
    b += len;
  }
  return out;
}

Plan make_plan(int ranks, const std::vector<int>& k, const std::vector<int>& order_in,
               std::int64_t pixels) {
  if (ranks < 1) throw Error("need at least one rank, got " + std::to_string(ranks));
  if (pixels < 0) throw Error("pixel count must not be negative");
  for (int x : k)
    if (x < 2)
      throw Error("invalid radix-k vector [" + join_ints(k) + "]: every k must be at least 2");
  const std::vector<int> order = order_in.empty() ? identity_order(ranks) : order_in;
  check_order(order, ranks);
  const long long vranks = product(k);
  if (vranks > ranks || 2 * vranks < ranks)
    throw Error("radix-k vector [" + join_ints(k) + "] multiplies to " + product_text(k) +
                ", which cannot serve " + std::to_string(ranks) +
                " ranks (folding needs product <= ranks <= 2 * product)");

  Plan plan;
  plan.ranks = ranks;
  plan.pixels = pixels;
  plan.k = k;
  plan.order = order;
  plan.rank.resize(static_cast<std::size_t>(ranks));

  // Fold adjacent visibility positions (2j, 2j+1): the back one sends to the front one.
  const int folds = ranks - static_cast<int>(vranks);
  for (int j = 0; j < folds; ++j) {
    const int front = order[static_cast<std::size_t>(2 * j)],
              back = order[static_cast<std::size_t>(2 * j + 1)];
    plan.rank[static_cast<std::size_t>(front)].fold = RankPlan::Fold::receive;
    plan.rank[static_cast<std::size_t>(front)].fold_peer = back;
    plan.rank[static_cast<std::size_t>(back)].fold = RankPlan::Fold::send;
    plan.rank[static_cast<std::size_t>(back)].fold_peer = front;
    plan.virtual_ranks.push_back(front);
  }
  for (int p = 2 * folds; p < ranks; ++p)
    plan.virtual_ranks.push_back(order[static_cast<std::size_t>(p)]);

  for (int v = 0; v < static_cast<int>(vranks); ++v) {
    RankPlan& rp =
        plan.rank[static_cast<std::size_t>(plan.virtual_ranks[static_cast<std::size_t>(v)])];
    rp.virtual_rank = v;
    Range range{0, pixels};
    int stride = 1;
    for (int ki : k) {
      const int digit = (v / stride) % ki, base = v - digit * stride;
      Round round;
      round.position = digit;
      round.input = range;
      round.pieces = split_range(range, ki);
      for (int m = 0; m < ki; ++m)
        round.group.push_back(plan.virtual_ranks[static_cast<std::size_t>(base + m * stride)]);
      range = round.pieces[static_cast<std::size_t>(digit)];
      rp.rounds.push_back(std::move(round));
      stride *= ki;
    }
    rp.result = range;
  }
  return plan;
}

Plan make_root_plan(int ranks, const std::vector<int>& order, std::int64_t pixels, int root) {
  if (root < 0 || root >= ranks)
    throw Error("root " + std::to_string(root) + " is not a rank of a " + std::to_string(ranks) +
                "-rank plan");
  Plan plan =
      make_plan(ranks, ranks > 1 ? std::vector<int>{ranks} : std::vector<int>{}, order, pixels);
  for (RankPlan& rp : plan.rank) {
    if (rp.rounds.empty()) continue;
    Round& rd = rp.rounds.front();
    // Pieces tile the range in order: empty ones before the root's, the whole range, empty ones.
    bool past = false;
    for (std::size_t m = 0; m < rd.group.size(); ++m) {
      const bool mine = rd.group[m] == root;
      rd.pieces[m] = mine ? Range{0, pixels} : past ? Range{pixels, pixels} : Range{0, 0};
      past = past || mine;
    }
    rp.result = rd.pieces[static_cast<std::size_t>(rd.position)];
  }
  return plan;
}

bool Plan::onto_root() const {
  if (ranks < 2 || k.size() != 1 || k[0] != ranks || pixels == 0) return false;
  for (const RankPlan& rp : rank)
    if (rp.result == Range{0, pixels}) return true;
  return false;
}

bool root_plan_pays(int ranks, std::int64_t pixels, int bytes_per_pixel) {
  if (ranks < 2 || pixels <= 0 || bytes_per_pixel <= 0) return false;
  // In doubles: no product of a huge image overflows.
  return static_cast<double>(pixels) * bytes_per_pixel < static_cast<double>(kRootPlanImageBytes);
}

Plan plan_for(const Strategy& s, int ranks, const std::vector<int>& order, std::int64_t pixels,
              int root) {
  return s.kind == Strategy::Kind::root ? make_root_plan(ranks, order, pixels, root)
                                        : make_plan(ranks, resolve_k(s, ranks), order, pixels);
}

void Plan::validate() const {
  auto fail = [](const std::string& m) { throw Error("invalid plan: " + m); };
  if (ranks < 1) fail("no ranks");
  if (static_cast<int>(rank.size()) != ranks) fail("per-rank table has the wrong size");
  check_order(order, ranks);
  for (int x : k)
    if (x < 2) fail("a k below 2 in [" + join_ints(k) + "]");
  const long long vranks = product(k);
  if (static_cast<long long>(virtual_ranks.size()) != vranks)
    fail("virtual rank count differs from prod(k)");

  // Visibility positions each survivor stands for: its own and, if it received a fold, its
  // partner's.
  std::vector<int> pos_of(static_cast<std::size_t>(ranks));
  for (int p = 0; p < ranks; ++p)
    pos_of[static_cast<std::size_t>(order[static_cast<std::size_t>(p)])] = p;
  auto span_of = [&](int r) {
    const RankPlan& rp = rank[static_cast<std::size_t>(r)];
    const int p = pos_of[static_cast<std::size_t>(r)];
    return rp.fold == RankPlan::Fold::receive ? std::pair{p, p + 1} : std::pair{p, p};
  };

  int senders = 0;
  for (int r = 0; r < ranks; ++r) {
    const RankPlan& rp = rank[static_cast<std::size_t>(r)];
    const std::string who = "rank " + std::to_string(r) + ": ";
    if (rp.fold != RankPlan::Fold::none) {
      if (rp.fold_peer < 0 || rp.fold_peer >= ranks || rp.fold_peer == r)
        fail(who + "bad fold partner");
      const RankPlan& peer = rank[static_cast<std::size_t>(rp.fold_peer)];
      const auto expect =
          rp.fold == RankPlan::Fold::send ? RankPlan::Fold::receive : RankPlan::Fold::send;
      if (peer.fold != expect || peer.fold_peer != r) fail(who + "fold partner does not match");
      const int mine = pos_of[static_cast<std::size_t>(r)],
                theirs = pos_of[static_cast<std::size_t>(rp.fold_peer)];
      if ((rp.fold == RankPlan::Fold::send ? theirs + 1 : mine + 1) !=
          (rp.fold == RankPlan::Fold::send ? mine : theirs))
        fail(who + "fold partners are not adjacent in visibility order (front receives)");
    }
    if (rp.fold == RankPlan::Fold::send) {
      ++senders;
      if (rp.virtual_rank != -1 || !rp.rounds.empty() || !rp.result.empty())
        fail(who + "fold sender has work after folding");
      continue;
    }
    if (rp.virtual_rank < 0 || rp.virtual_rank >= vranks ||
        virtual_ranks[static_cast<std::size_t>(rp.virtual_rank)] != r)
      fail(who + "virtual rank table is inconsistent");
    if (rp.rounds.size() != k.size()) fail(who + "wrong number of rounds");
    Range held{0, pixels};
    for (std::size_t i = 0; i < rp.rounds.size(); ++i) {
      const Round& rd = rp.rounds[i];
      const std::string where = who + "round " + std::to_string(i) + ": ";
      if (static_cast<int>(rd.group.size()) != k[i] || rd.pieces.size() != rd.group.size())
        fail(where + "group size is not k");
      if (rd.position < 0 || rd.position >= k[i] ||
          rd.group[static_cast<std::size_t>(rd.position)] != r)
        fail(where + "rank is not at its position in its group");
      if (!(rd.input == held)) fail(where + "input range is not the range held");
      std::int64_t b = rd.input.begin;
      for (const Range& pc : rd.pieces) {
        if (pc.begin != b || pc.end < pc.begin)
          fail(where + "pieces do not tile the input in order");
        b = pc.end;
      }
      if (b != rd.input.end) fail(where + "pieces do not cover the input");
      for (std::size_t m = 0; m < rd.group.size(); ++m) {
        const int g = rd.group[m];
        if (g < 0 || g >= ranks) fail(where + "group names a rank out of range");
        const RankPlan& gp = rank[static_cast<std::size_t>(g)];
        if (gp.rounds.size() != rp.rounds.size()) fail(where + "group member has different rounds");
        const Round& gr = gp.rounds[i];
        if (gr.group != rd.group || !(gr.input == rd.input) || gr.pieces != rd.pieces ||
            gr.position != static_cast<int>(m))
          fail(where + "group members disagree on the round");
      }
      held = rd.pieces[static_cast<std::size_t>(rd.position)];
    }
    if (!(rp.result == held)) fail(who + "result is not the range held after the last round");
  }
  if (senders != ranks - vranks) fail("fold sender count is not ranks - prod(k)");

  // Contiguity: in round i, a member stands for the visibility positions of its round-(i-1)
  // subtree. Recompute subtree spans round by round and require groups to be contiguous runs.
  std::vector<std::pair<int, int>> span(static_cast<std::size_t>(ranks));
  for (int r = 0; r < ranks; ++r) span[static_cast<std::size_t>(r)] = span_of(r);
  for (std::size_t i = 0; i < k.size(); ++i) {
    std::vector<std::pair<int, int>> next = span;
    for (int r : virtual_ranks) {
      const Round& rd = rank[static_cast<std::size_t>(r)].rounds[i];
      int expect = span[static_cast<std::size_t>(rd.group[0])].first;
      for (int g : rd.group) {
        if (span[static_cast<std::size_t>(g)].first != expect)
          fail("rank " + std::to_string(r) + " round " + std::to_string(i) +
               ": group is not a contiguous run of visibility order, front to back");
        expect = span[static_cast<std::size_t>(g)].second + 1;
      }
      next[static_cast<std::size_t>(r)] = {span[static_cast<std::size_t>(rd.group.front())].first,
                                           span[static_cast<std::size_t>(rd.group.back())].second};
    }
    span = next;
  }

  // Every pixel ends on exactly one rank.
  std::vector<Range> results;
  for (int r : virtual_ranks) results.push_back(rank[static_cast<std::size_t>(r)].result);
  std::sort(results.begin(), results.end(),
            [](const Range& a, const Range& b) { return a.begin < b.begin; });
  std::int64_t b = 0;
  for (const Range& x : results) {
    if (x.empty()) continue;
    if (x.begin != b) fail("result ranges do not tile the image exactly once");
    b = x.end;
  }
  if (b != pixels) fail("result ranges do not cover the image");
}

std::string Plan::to_text() const {
  std::ostringstream o;
  o << "numacomp-plan 1\n";
  o << "ranks " << ranks << "\npixels " << pixels << "\nk " << join_ints(k, " ") << "\norder "
    << join_ints(order, " ") << "\nvirtual " << join_ints(virtual_ranks, " ") << "\n";
  static const char* fold_names[] = {"none", "send", "receive"};
  for (int r = 0; r < ranks; ++r) {
    const RankPlan& rp = rank[static_cast<std::size_t>(r)];
    o << "rank " << r << " virtual " << rp.virtual_rank << " fold "
      << fold_names[static_cast<int>(rp.fold)] << " " << rp.fold_peer << " result "
      << rp.result.begin << " " << rp.result.end << "\n";
    for (std::size_t i = 0; i < rp.rounds.size(); ++i) {
      const Round& rd = rp.rounds[i];
      o << "  round " << i << " input " << rd.input.begin << " " << rd.input.end << " position "
        << rd.position << " group " << join_ints(rd.group, " ") << " pieces";
      for (const Range& p : rd.pieces) o << " " << p.begin << " " << p.end;
      o << "\n";
    }
  }
  return o.str();
}

Plan parse_plan(std::string_view text) {
  std::istringstream in{std::string(text)};
  std::string line, word;
  auto bad = [](const std::string& why) -> Error { return Error("cannot parse plan: " + why); };
  // Integers that fit an int; a longer or non-numeric token is an error, not a wrapped value or
  // an exception of the standard library's.
  auto to_int = [&](const std::string& tok) {
    int v = 0;
    const auto [end, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
    if (ec != std::errc() || end != tok.data() + tok.size()) throw bad("not an integer: " + tok);
    return v;
  };
  auto ints = [&](std::istringstream& ls) {
    std::vector<int> v;
    std::string tok;
    while (ls >> tok) v.push_back(to_int(tok));
    return v;
  };
  if (!std::getline(in, line) || line != "numacomp-plan 1")
    throw bad("missing header 'numacomp-plan 1'");
  Plan p;
  RankPlan* current = nullptr;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    if (!(ls >> word)) continue;
    if (word == "ranks") {
      // Once only: the rank lines that follow point into p.rank.
      if (!p.rank.empty()) throw bad("second ranks line: " + line);
      ls >> p.ranks;
      // Every rank has a line of its own, so a text cannot describe more ranks than it has
      // bytes: a larger count is refused before anything of its size is allocated.
      if (p.ranks < 1 || p.ranks > (1 << 24) || static_cast<std::size_t>(p.ranks) > text.size())
        throw bad("rank count out of range");
      p.rank.assign(static_cast<std::size_t>(p.ranks), {});
    } else if (word == "pixels") {
      ls >> p.pixels;
    } else if (word == "k") {
      p.k = ints(ls);
    } else if (word == "order") {
      p.order = ints(ls);
    } else if (word == "virtual") {
      p.virtual_ranks = ints(ls);
    } else if (word == "rank") {
      int r = -1;
      std::string kw1, kw2, fold, kw3;
      RankPlan rp;
      ls >> r >> kw1 >> rp.virtual_rank >> kw2 >> fold >> rp.fold_peer >> kw3 >> rp.result.begin >>
          rp.result.end;
      if (!ls || kw1 != "virtual" || kw2 != "fold" || kw3 != "result")
        throw bad("malformed rank line: " + line);
      if (r < 0 || r >= p.ranks) throw bad("rank out of range: " + line);
      if (fold == "none")
        rp.fold = RankPlan::Fold::none;
      else if (fold == "send")
        rp.fold = RankPlan::Fold::send;
      else if (fold == "receive")
        rp.fold = RankPlan::Fold::receive;
      else
        throw bad("unknown fold '" + fold + "'");
      p.rank[static_cast<std::size_t>(r)] = rp;
      current = &p.rank[static_cast<std::size_t>(r)];
    } else if (word == "round") {
      if (!current) throw bad("round before any rank line");
      Round rd;
      std::size_t idx;
      std::string kw;
      ls >> idx >> kw >> rd.input.begin >> rd.input.end;
      if (!ls || kw != "input" || idx != current->rounds.size())
        throw bad("malformed round line: " + line);
      ls >> kw >> rd.position;
      if (kw != "position") throw bad("malformed round line: " + line);
      ls >> kw;
      if (kw != "group") throw bad("malformed round line: " + line);
      std::string tok;
      while (ls >> tok && tok != "pieces") rd.group.push_back(to_int(tok));
      if (tok != "pieces") throw bad("malformed round line: " + line);
      std::int64_t b, e;
      while (ls >> b >> e) rd.pieces.push_back({b, e});
      current->rounds.push_back(std::move(rd));
    } else {
      throw bad("unknown line: " + line);
    }
  }
  return p;
}

PlanProgram plan_program(const Plan& plan) {
  PlanProgram prog;
  prog.ranks = plan.ranks;
  prog.order = plan.order.empty() ? identity_order(plan.ranks) : plan.order;
  // The segments: every piece boundary of every round (pieces nest, so these are the last round's
  // pieces), and the results.
  std::vector<std::int64_t> cuts{0, plan.pixels};
  for (const RankPlan& rp : plan.rank) {
    for (const Round& rd : rp.rounds)
      for (const Range& piece : rd.pieces) cuts.insert(cuts.end(), {piece.begin, piece.end});
    cuts.insert(cuts.end(), {rp.result.begin, rp.result.end});
  }
  std::sort(cuts.begin(), cuts.end());
  cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
  auto holds = [](Range r, std::int64_t p) { return r.begin <= p && p < r.end; };
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    PlanProgram::Segment seg;
    seg.pixels = {cuts[c], cuts[c + 1]};
    if (seg.pixels.empty() || seg.pixels.begin < 0 || seg.pixels.end > plan.pixels) continue;
    const std::int64_t p = seg.pixels.begin;  // every pixel of the segment is blended alike
    for (int r = 0; r < plan.ranks; ++r) {
      const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
      if (rp.fold == RankPlan::Fold::receive) seg.blends.push_back({r, rp.fold_peer, false});
    }
    for (int round = 0; round < plan.rounds(); ++round)
      for (int r = 0; r < plan.ranks; ++r) {
        const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
        if (rp.fold == RankPlan::Fold::send) continue;
        const Round& rd = rp.rounds[static_cast<std::size_t>(round)];
        if (!holds(rd.pieces[static_cast<std::size_t>(rd.position)], p)) continue;
        // The executor's order: members in front from nearest to farthest, then those behind.
        for (int m = rd.position - 1; m >= 0; --m)
          seg.blends.push_back({r, rd.group[static_cast<std::size_t>(m)], true});
        for (int m = rd.position + 1; m < static_cast<int>(rd.group.size()); ++m)
          seg.blends.push_back({r, rd.group[static_cast<std::size_t>(m)], false});
      }
    seg.result = -1;
    for (int r = 0; r < plan.ranks; ++r)
      if (holds(plan.rank[static_cast<std::size_t>(r)].result, p)) seg.result = r;
    if (seg.result < 0)
      throw Error("plan_program: no rank holds the result at pixel " + std::to_string(p));
    prog.segments.push_back(std::move(seg));
  }
  return prog;
}

}  // namespace numacomp
