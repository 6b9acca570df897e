// Plans in one process (the fast tier of tests, no MPI): every rank's plan for P = 1..16, every
// ordered factorisation of every P' with P' <= P <= 2 P' (folding included), several visibility
// orders and pixel counts, checked against the radix-k definition in collectives/plan.hpp by an
// independent re-derivation, not by Plan::validate() alone.
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <numeric>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/error.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::factorisations;
using test::random_order;
using test::to_string;

constexpr std::int64_t kPixelCounts[] = {0, 1, 7, 21, 509 * 503};

int product(const std::vector<int>& k) {
  return std::accumulate(k.begin(), k.end(), 1, [](int a, int b) { return a * b; });
}

// The split rule restated from plan.hpp: k near-equal contiguous pieces, the first size % k of them
// one pixel longer.
std::vector<Range> expected_split(Range r, int k) {
  std::vector<Range> out;
  const std::int64_t n = r.size(), q = n / k, rem = n % k;
  std::int64_t at = r.begin;
  for (int d = 0; d < k; ++d) {
    const std::int64_t len = q + (d < rem ? 1 : 0);
    out.push_back({at, at + len});
    at += len;
  }
  return out;
}

std::string str(Range r) {
  return "[" + std::to_string(r.begin) + "," + std::to_string(r.end) + ")";
}

std::string label(int P, const std::vector<int>& k, const std::vector<int>& order, std::int64_t N) {
  return "P=" + std::to_string(P) + " k=" + to_string(k) + " order=" + to_string(order) +
         " N=" + std::to_string(N);
}

// Checks `plan` against the definition (failures are recorded by the EXPECTs).
void check_plan(const Plan& plan, int P, const std::vector<int>& k, const std::vector<int>& order,
                std::int64_t N) {
  SCOPED_TRACE(label(P, k, order, N));
  const std::vector<int> ord = order.empty() ? identity_order(P) : order;
  ASSERT_EQ(plan.ranks, P);
  ASSERT_EQ(plan.pixels, N);
  ASSERT_EQ(plan.k, k);
  ASSERT_EQ(plan.order, ord);
  ASSERT_EQ(plan.rank.size(), static_cast<std::size_t>(P));
  ASSERT_EQ(plan.rounds(), static_cast<int>(k.size()));

  // --- folding: positions 2j+1 -> 2j for j < P - P' -------------------------------------------
  const int Pv = product(k);
  const int folds = P - Pv;
  ASSERT_GE(folds, 0);
  ASSERT_LE(folds, Pv);
  std::vector<int> survivors;  // actual ranks of the virtual ranks, front to back
  std::vector<Range> cover;    // visibility positions [lo, hi) each virtual rank stands for
  int fold_senders = 0;
  for (int pos = 0; pos < P; ++pos) {
    const int r = ord[pos];
    const RankPlan& rp = plan.rank[r];
    if (pos < 2 * folds && pos % 2 == 1) {
      ++fold_senders;
      EXPECT_EQ(rp.fold, RankPlan::Fold::send) << "rank " << r;
      EXPECT_EQ(rp.fold_peer, ord[pos - 1]) << "fold sender " << r << " must send to the adjacent "
                                            << "front position";
      EXPECT_EQ(rp.virtual_rank, -1);
      EXPECT_TRUE(rp.rounds.empty()) << "fold sender " << r << " takes part in rounds";
      EXPECT_TRUE(rp.result.empty()) << "fold sender " << r << " holds " << str(rp.result);
      continue;
    }
    if (pos < 2 * folds) {
      EXPECT_EQ(rp.fold, RankPlan::Fold::receive) << "rank " << r;
      EXPECT_EQ(rp.fold_peer, ord[pos + 1]);
      cover.push_back({pos, pos + 2});
    } else {
      EXPECT_EQ(rp.fold, RankPlan::Fold::none) << "rank " << r;
      cover.push_back({pos, pos + 1});
    }
    EXPECT_EQ(rp.virtual_rank, static_cast<int>(survivors.size())) << "rank " << r;
    survivors.push_back(r);
  }
  ASSERT_EQ(static_cast<int>(survivors.size()), Pv);
  ASSERT_EQ(plan.virtual_ranks, survivors);
  EXPECT_EQ(fold_senders, P - Pv) << "fold messages (each of N pixels)";
  for (int pos = 0; pos < P; ++pos)
    if (plan.rank[ord[pos]].fold != RankPlan::Fold::send) {
      EXPECT_NE(plan.rank[ord[pos]].fold_peer, ord[pos]) << "fold to itself";
    }
  for (int v = 0; v < Pv; ++v)
    ASSERT_EQ(plan.rank[survivors[v]].rounds.size(), k.size()) << "rank " << survivors[v];

  // --- rounds
  // -------------------------------------------------------------------------------------
  std::vector<Range> held(static_cast<std::size_t>(Pv), Range{0, N});
  std::int64_t s = 1;  // stride: product of the earlier k
  for (std::size_t i = 0; i < k.size(); ++i) {
    SCOPED_TRACE("round " + std::to_string(i) + " (k=" + std::to_string(k[i]) + ")");
    const int ki = k[i];
    const std::int64_t after = Pv / (s * ki);  // product of the later k
    std::int64_t messages = 0, pixels_sent = 0;
    std::vector<Range> next_held = held;
    std::vector<Range> next_cover = cover;
    std::vector<Range> distinct;  // the s ranges held in this round (one per low-digit value)
    for (int v = 0; v < Pv; ++v) {
      const int me = survivors[v];
      const Round& rd = plan.rank[me].rounds[i];
      const int d = static_cast<int>((v / s) % ki);
      const std::int64_t base = v - d * s;
      std::vector<int> want_group;
      for (int j = 0; j < ki; ++j) want_group.push_back(survivors[base + j * s]);
      EXPECT_EQ(rd.group, want_group) << "virtual rank " << v;
      EXPECT_EQ(rd.position, d) << "virtual rank " << v;
      if (rd.position >= 0 && rd.position < static_cast<int>(rd.group.size())) {
        EXPECT_EQ(rd.group[rd.position], me) << "group[position] is not the rank itself";
      }
      EXPECT_EQ(std::count(rd.group.begin(), rd.group.end(), me), 1)
          << "rank " << me << " appears in its group other than once: it would send to itself";
      EXPECT_EQ(rd.input, held[v]) << "virtual rank " << v;
      const std::vector<Range> want_pieces = expected_split(held[v], ki);
      EXPECT_EQ(rd.pieces, want_pieces) << "virtual rank " << v;
      // Every member holds the same range and lists the same group and pieces.
      for (int j = 0; j < ki; ++j) {
        const Round& other = plan.rank[want_group[j]].rounds[i];
        EXPECT_EQ(other.group, rd.group);
        EXPECT_EQ(other.input, rd.input);
        EXPECT_EQ(other.pieces, rd.pieces);
      }
      // The group's members stand for contiguous runs of visibility order, front to back.
      if (d == 0) {
        for (int j = 0; j + 1 < ki; ++j)
          EXPECT_EQ(cover[base + j * s].end, cover[base + (j + 1) * s].begin)
              << "group of virtual rank " << v << " is not a contiguous run front to back";
        for (int j = 0; j < ki; ++j)
          next_cover[base + j * s] = {cover[base].begin, cover[base + (ki - 1) * s].end};
        if (v / (s * ki) == 0) distinct.push_back(held[v]);
      }
      messages += static_cast<std::int64_t>(rd.group.size()) - 1;
      if (rd.position >= 0 && rd.position < static_cast<int>(rd.pieces.size()))
        pixels_sent += rd.input.size() - rd.pieces[rd.position].size();
      next_held[v] = want_pieces[d];
    }
    // Radix-k counts: each of the P' virtual ranks sends k_i - 1 messages. A group holding range R
    // sends (k_i - 1) |R| pixels (every member sends all of R except its own piece); the s ranges
    // held in round i tile [0, N) and each is held by prod_{j>i} k_j groups, so the round moves
    // exactly (k_i - 1) * N * prod_{j>i} k_j pixels.
    EXPECT_EQ(messages, static_cast<std::int64_t>(Pv) * (ki - 1));
    EXPECT_EQ(pixels_sent, (ki - 1) * N * after);
    // Nested near-equal splits: each range of round i has floor(N/s) or ceil(N/s) pixels, the
    // longer ones exactly N mod s of them.
    EXPECT_EQ(static_cast<std::int64_t>(distinct.size()), s);
    std::int64_t longer = 0;
    for (const Range& r : distinct) {
      EXPECT_TRUE(r.size() == N / s || r.size() == N / s + 1) << str(r);
      if (r.size() == N / s + 1) ++longer;
    }
    EXPECT_EQ(longer, N % s);
    held = next_held;
    cover = next_cover;
    s *= ki;
  }

  // --- results: every pixel on exactly one rank
  // ---------------------------------------------------
  std::vector<Range> results;
  for (int v = 0; v < Pv; ++v) {
    const RankPlan& rp = plan.rank[survivors[v]];
    EXPECT_EQ(rp.result, held[v]) << "virtual rank " << v;
    EXPECT_TRUE(rp.result.size() == N / Pv || rp.result.size() == N / Pv + 1) << str(rp.result);
    EXPECT_EQ(cover[v], (Range{0, P})) << "virtual rank " << v << " did not combine all positions";
  }
  for (const RankPlan& rp : plan.rank)
    if (!rp.result.empty()) results.push_back(rp.result);
  std::sort(results.begin(), results.end(),
            [](const Range& a, const Range& b) { return a.begin < b.begin; });
  std::int64_t at = 0;
  for (const Range& r : results) {
    EXPECT_EQ(r.begin, at) << "results do not tile [0, N): gap or overlap at " << at;
    at = r.end;
  }
  EXPECT_EQ(at, N) << "results do not cover [0, N)";
}

void expect_same_plan(const Plan& a, const Plan& b) {
  EXPECT_EQ(a.ranks, b.ranks);
  EXPECT_EQ(a.pixels, b.pixels);
  EXPECT_EQ(a.k, b.k);
  EXPECT_EQ(a.order, b.order);
  EXPECT_EQ(a.virtual_ranks, b.virtual_ranks);
  ASSERT_EQ(a.rank.size(), b.rank.size());
  for (std::size_t r = 0; r < a.rank.size(); ++r) {
    const RankPlan &x = a.rank[r], &y = b.rank[r];
    EXPECT_EQ(x.fold, y.fold) << "rank " << r;
    EXPECT_EQ(x.fold_peer, y.fold_peer) << "rank " << r;
    EXPECT_EQ(x.virtual_rank, y.virtual_rank) << "rank " << r;
    EXPECT_EQ(x.result, y.result) << "rank " << r;
    ASSERT_EQ(x.rounds.size(), y.rounds.size()) << "rank " << r;
    for (std::size_t i = 0; i < x.rounds.size(); ++i) {
      EXPECT_EQ(x.rounds[i].group, y.rounds[i].group) << "rank " << r << " round " << i;
      EXPECT_EQ(x.rounds[i].position, y.rounds[i].position) << "rank " << r << " round " << i;
      EXPECT_EQ(x.rounds[i].input, y.rounds[i].input) << "rank " << r << " round " << i;
      EXPECT_EQ(x.rounds[i].pieces, y.rounds[i].pieces) << "rank " << r << " round " << i;
    }
  }
}

// Every (P, k) with prod(k) = P' and P' <= P <= 2 P'.
struct Case {
  int P;
  std::vector<int> k;
};
std::vector<Case> all_cases() {
  std::vector<Case> out;
  for (int P = 1; P <= 16; ++P)
    for (int Pv = (P + 1) / 2; Pv <= P; ++Pv)
      for (const std::vector<int>& k : factorisations(Pv)) out.push_back({P, k});
  return out;
}

std::vector<std::vector<int>> orders_for(int P) {
  return {identity_order(P), random_order(P, 1000 + P), random_order(P, 2000 + P)};
}

TEST(Plan, EveryFactorisationFoldAndOrder) {
  int plans = 0;
  for (const Case& c : all_cases())
    for (const std::vector<int>& order : orders_for(c.P))
      for (std::int64_t N : kPixelCounts) {
        Plan plan;
        try {
          plan = make_plan(c.P, c.k, order, N);
        } catch (const std::exception& e) {
          ADD_FAILURE() << label(c.P, c.k, order, N) << ": make_plan threw: " << e.what();
          continue;
        }
        EXPECT_NO_THROW(plan.validate()) << label(c.P, c.k, order, N);
        check_plan(plan, c.P, c.k, order, N);
        ++plans;
      }
  EXPECT_GT(plans, 1000);
}

// The independent checker itself is not vacuous: it flags a corrupted plan.
int failures_of(const std::function<void()>& f) {
  testing::TestPartResultArray results;
  {
    testing::ScopedFakeTestPartResultReporter reporter(
        testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &results);
    f();
  }
  return results.size();
}

TEST(Plan, CheckerFlagsCorruptPlans) {
  const Plan good = make_plan(6, {3, 2}, random_order(6, 9), 21);
  EXPECT_EQ(failures_of([&] { check_plan(good, 6, {3, 2}, good.order, 21); }), 0);
  Plan p = good;
  std::swap(p.rank[p.virtual_ranks[0]].result, p.rank[p.virtual_ranks[1]].result);
  EXPECT_GT(failures_of([&] { check_plan(p, 6, {3, 2}, good.order, 21); }), 0);
  p = good;
  p.rank[p.virtual_ranks[2]].rounds[1].pieces[0].end += 1;
  EXPECT_GT(failures_of([&] { check_plan(p, 6, {3, 2}, good.order, 21); }), 0);
  p = good;
  std::swap(p.rank[p.virtual_ranks[3]].rounds[0].group[0],
            p.rank[p.virtual_ranks[3]].rounds[0].group[2]);
  EXPECT_GT(failures_of([&] { check_plan(p, 6, {3, 2}, good.order, 21); }), 0);
  const Plan folded = make_plan(5, {2, 2}, {}, 21);
  EXPECT_EQ(failures_of([&] { check_plan(folded, 5, {2, 2}, {}, 21); }), 0);
  p = folded;
  p.rank[1].fold_peer = 2;
  EXPECT_GT(failures_of([&] { check_plan(p, 5, {2, 2}, {}, 21); }), 0);
}

TEST(Plan, EmptyOrderIsIdentity) {
  for (int P : {1, 2, 5, 8}) {
    const std::vector<int> k = test::factorisations(P).back();
    const Plan a = make_plan(P, k, {}, 21), b = make_plan(P, k, identity_order(P), 21);
    expect_same_plan(a, b);
    check_plan(a, P, k, {}, 21);
  }
}

TEST(Plan, TextRoundTrip) {
  for (const Case& c : all_cases())
    for (const std::vector<int>& order : orders_for(c.P))
      for (std::int64_t N : {std::int64_t{0}, std::int64_t{7}, std::int64_t{509 * 503}}) {
        SCOPED_TRACE(label(c.P, c.k, order, N));
        const Plan plan = make_plan(c.P, c.k, order, N);
        const std::string text = plan.to_text();
        EXPECT_FALSE(text.empty());
        Plan back;
        try {
          back = parse_plan(text);
        } catch (const std::exception& e) {
          ADD_FAILURE() << "parse_plan threw: " << e.what() << "\n" << text;
          continue;
        }
        expect_same_plan(plan, back);
        EXPECT_EQ(back.to_text(), text);
      }
}

// The root plan: one round of every rank in visibility order, the root keeping every pixel and
// the others nothing, at every rank count, order, root and size; valid, read back from its text,
// and its program one segment of P - 1 blends whose result is the root's.
TEST(Plan, RootPlanKeepsEveryPixelOnTheRoot) {
  int plans = 0;
  for (int P = 1; P <= 9; ++P)
    for (const std::vector<int>& order : orders_for(P))
      for (const std::int64_t N :
           {std::int64_t{0}, std::int64_t{1}, std::int64_t{7}, std::int64_t{509 * 503}})
        for (int root = 0; root < P; ++root) {
          SCOPED_TRACE(label(P, {P}, order, N) + " root " + std::to_string(root));
          const Plan plan = make_root_plan(P, order, N, root);
          EXPECT_NO_THROW(plan.validate());
          EXPECT_EQ(plan.onto_root(), P > 1 && N > 0);
          EXPECT_EQ(plan.k, P > 1 ? std::vector<int>{P} : std::vector<int>{});
          for (int r = 0; r < P; ++r) {
            const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
            EXPECT_EQ(rp.fold, RankPlan::Fold::none);
            if (r == root) {
              EXPECT_EQ(rp.result, (Range{0, N}));
            } else {
              EXPECT_TRUE(rp.result.empty())
                  << "rank " << r << " holds " << rp.result.begin << ".." << rp.result.end;
            }
            if (P == 1) continue;
            ASSERT_EQ(rp.rounds.size(), 1u);
            EXPECT_EQ(rp.rounds[0].group, order.empty() ? identity_order(P) : order);
          }
          expect_same_plan(plan, parse_plan(plan.to_text()));
          if (N > 0) {
            const PlanProgram prog = plan_program(plan);
            ASSERT_EQ(prog.segments.size(), 1u);
            EXPECT_EQ(prog.segments[0].result, root);
            EXPECT_EQ(static_cast<int>(prog.segments[0].blends.size()), P - 1);
          }
          ++plans;
        }
  EXPECT_GT(plans, 300);
  EXPECT_THROW(make_root_plan(4, {}, 10, 4), Error) << "root out of range";
  EXPECT_THROW(make_root_plan(4, {}, 10, -1), Error) << "negative root";
  EXPECT_THROW(make_root_plan(4, {0, 1, 2}, 10, 0), Error) << "order too short";
  // A direct send's plan has the same k-vector and is not the root plan.
  EXPECT_FALSE(make_plan(4, {4}, {}, 10).onto_root());
  // plan_for takes the root plan for the root strategy only.
  EXPECT_TRUE(plan_for(Strategy::parse("root"), 5, {}, 10, 3).onto_root());
  EXPECT_EQ(plan_for(Strategy::parse("root"), 5, {}, 10, 3).rank[3].result, (Range{0, 10}));
  EXPECT_FALSE(plan_for(Strategy::parse("direct"), 5, {}, 10, 3).onto_root());
}

// The size below which Strategy auto gives every image to the root (ranks that share cores).
TEST(Plan, RootPlanPaysBelowTheImageBytes) {
  EXPECT_FALSE(root_plan_pays(1, 64 * 64, 8)) << "one rank has no rounds";
  EXPECT_TRUE(root_plan_pays(2, 64 * 64, 8));
  EXPECT_TRUE(root_plan_pays(8, 128 * 128, 8));  // images of 128 KiB
  EXPECT_FALSE(root_plan_pays(8, 256 * 256, 8));
  EXPECT_FALSE(root_plan_pays(3, 128 * 128, 16));  // rgba32f over: 256 KiB
  // The bound itself: below kRootPlanImageBytes an image, not at it.
  EXPECT_TRUE(root_plan_pays(5, kRootPlanImageBytes / 20 - 1, 20));
  EXPECT_FALSE(root_plan_pays(5, kRootPlanImageBytes / 8, 8));
  EXPECT_FALSE(root_plan_pays(4, 0, 8)) << "no pixels";
  EXPECT_FALSE(root_plan_pays(4, std::int64_t{1} << 40, 20)) << "no overflow";
}

TEST(Plan, ParseRejectsJunk) {
  EXPECT_THROW(parse_plan("this is not a plan"), Error);
  EXPECT_THROW(parse_plan(""), Error);
}

// Inputs the plan fuzzer (tests/fuzz/fuzz_plan.cpp) found: each gave a standard-library exception
// or a dangling pointer instead of numacomp::Error.
TEST(Plan, ParseRejectsMalformedNumbers) {
  const std::string head = "numacomp-plan 1\nranks 2\npixels 4\nk 2\norder 0 1\nvirtual 0 1\n";
  const std::string rank0 = "rank 0 virtual 0 fold none -1 result 0 2\n";
  // A group member that is not a number (std::stoi threw std::invalid_argument).
  EXPECT_THROW(
      parse_plan(head + rank0 + "  round 0 input 0 4 position 0 group 0 \x01 pieces 0 2 2 4\n"),
      Error);
  // One beyond int (std::stoi threw std::out_of_range; ints() wrapped it silently).
  EXPECT_THROW(
      parse_plan(head + rank0 + "  round 0 input 0 4 position 0 group 0 4294967297 pieces 0 2\n"),
      Error);
  EXPECT_THROW(parse_plan("numacomp-plan 1\nranks 2\nk 4294967298\n"), Error);
  // A parsed k whose product overflowed a long long in validate() (UBSan: signed overflow), found
  // by a longer fuzzing run: now a k below 2 or a product beyond any rank count is refused.
  for (const std::string k : {"2 2 2 -333333333 8 1 -33333333 2 2323 232333333 0 1",
                              "65536 65536 65536 65536", "2 0", "2 1"}) {
    const Plan p = parse_plan("numacomp-plan 1\nranks 4\npixels 100\nk " + k +
                              "\norder 0 1 2 3\nvirtual 0 1 2 3\n");
    EXPECT_THROW(p.validate(), Error) << k;
  }
  // A second ranks line reallocated the ranks a following round line was added to.
  EXPECT_THROW(parse_plan(head + rank0 + "ranks 64\n  round 0 input 0 4 position 0 group 0 1\n"),
               Error);
}

// validate() must not be vacuous: each corruption of a good plan is caught.
TEST(Plan, ValidateCatchesCorruption) {
  const Plan good = make_plan(6, {3, 2}, random_order(6, 7), 21);
  ASSERT_NO_THROW(good.validate());
  {
    Plan p = good;  // overlapping results
    p.rank[p.virtual_ranks[0]].result.end += 1;
    EXPECT_THROW(p.validate(), Error) << "result overlap";
  }
  {
    Plan p = good;  // a pixel no rank holds
    p.rank[p.virtual_ranks[5]].result.end -= 1;
    p.rank[p.virtual_ranks[5]].rounds.back().pieces.back().end -= 1;
    EXPECT_THROW(p.validate(), Error) << "uncovered pixel";
  }
  {
    Plan p = good;  // group out of visibility order
    Round& r = p.rank[p.virtual_ranks[0]].rounds[0];
    std::swap(r.group[0], r.group[1]);
    EXPECT_THROW(p.validate(), Error) << "group order";
  }
  {
    Plan p = good;  // a rank sending to itself
    Round& r = p.rank[p.virtual_ranks[0]].rounds[0];
    r.group[1] = r.group[0];
    EXPECT_THROW(p.validate(), Error) << "self send";
  }
  {
    Plan p = good;  // pieces that do not tile the input
    Round& r = p.rank[p.virtual_ranks[1]].rounds[1];
    r.pieces[0].end += 1;
    EXPECT_THROW(p.validate(), Error) << "pieces";
  }
  const Plan folded = make_plan(7, {2, 2}, {}, 21);
  ASSERT_NO_THROW(folded.validate());
  {
    Plan p = folded;  // fold partner that is not adjacent
    for (RankPlan& rp : p.rank)
      if (rp.fold == RankPlan::Fold::send) {
        rp.fold_peer = (rp.fold_peer + 4) % 7;
        break;
      }
    EXPECT_THROW(p.validate(), Error) << "fold peer";
  }
}

TEST(Plan, MakePlanRejectsBadArguments) {
  EXPECT_THROW(make_plan(5, {2}, {}, 10), Error) << "P > 2 prod(k)";
  EXPECT_THROW(make_plan(3, {2, 2}, {}, 10), Error) << "prod(k) > P";
  EXPECT_THROW(make_plan(4, {4, 1}, {}, 10), Error) << "k = 1";
  EXPECT_THROW(make_plan(4, {-2, -2}, {}, 10), Error) << "negative k";
  EXPECT_THROW(make_plan(4, {0}, {}, 10), Error) << "k = 0";
  EXPECT_THROW(make_plan(4, {2, 2}, {0, 1, 2}, 10), Error) << "order too short";
  EXPECT_THROW(make_plan(4, {2, 2}, {0, 1, 1, 2}, 10), Error) << "order with duplicates";
  EXPECT_THROW(make_plan(4, {2, 2}, {0, 1, 2, 4}, 10), Error) << "order out of range";
  EXPECT_THROW(make_plan(4, {2, 2}, {}, -1), Error) << "negative pixel count";
  EXPECT_THROW(make_plan(0, {}, {}, 10), Error) << "no ranks";
}

TEST(Plan, SplitRange) {
  for (Range r : {Range{0, 0}, Range{0, 1}, Range{3, 10}, Range{5, 26}, Range{0, 509 * 503}})
    for (int k = 1; k <= 17; ++k) {
      EXPECT_EQ(split_range(r, k), expected_split(r, k)) << str(r) << " k=" << k;
    }
}

TEST(Plan, IdentityOrder) {
  EXPECT_EQ(identity_order(0), std::vector<int>{});
  EXPECT_EQ(identity_order(4), (std::vector<int>{0, 1, 2, 3}));
}

// --- resolve_k
// ------------------------------------------------------------------------------------
TEST(ResolveK, Direct) {
  EXPECT_EQ(resolve_k({Strategy::Kind::direct, {}}, 1), std::vector<int>{});
  for (int P = 2; P <= 16; ++P)
    EXPECT_EQ(resolve_k({Strategy::Kind::direct, {}}, P), std::vector<int>{P});
}

TEST(ResolveK, BinarySwapFoldsToTheLargestPowerOfTwo) {
  EXPECT_EQ(resolve_k({Strategy::Kind::bswap, {}}, 1), std::vector<int>{});
  for (int P = 2; P <= 40; ++P) {
    const std::vector<int> k = resolve_k({Strategy::Kind::bswap, {}}, P);
    int pow2 = 1;
    while (pow2 * 2 <= P) pow2 *= 2;
    EXPECT_EQ(product(k), pow2) << "P=" << P << " k=" << to_string(k);
    for (int f : k) EXPECT_EQ(f, 2) << "P=" << P;
    EXPECT_NO_THROW(make_plan(P, k, {}, 21).validate()) << "P=" << P;
  }
}

TEST(ResolveK, AutoIsValid) {
  EXPECT_EQ(resolve_k({}, 1), std::vector<int>{});
  for (int P = 2; P <= 64; ++P) {
    const std::vector<int> k = resolve_k({}, P);
    const int Pv = product(k);
    EXPECT_LE(Pv, P) << "P=" << P << " k=" << to_string(k);
    EXPECT_GE(2 * Pv, P) << "P=" << P << " k=" << to_string(k);
    EXPECT_FALSE(k.empty()) << "P=" << P;
    for (int f : k) EXPECT_GE(f, 2) << "P=" << P << " k=" << to_string(k);
    EXPECT_NO_THROW(make_plan(P, k, random_order(P, 5), 509 * 503).validate()) << "P=" << P;
  }
}

TEST(ResolveK, ExplicitFactorisationsAreKept) {
  for (int P = 2; P <= 16; ++P)
    for (const std::vector<int>& k : factorisations(P)) {
      EXPECT_EQ(resolve_k({Strategy::Kind::radixk, k}, P), k) << "P=" << P;
      EXPECT_EQ(
          resolve_k(Strategy::parse("radixk:" + to_string(k).substr(1, to_string(k).size() - 2)),
                    P),
          k);
    }
}

TEST(ResolveK, ProductMismatchNamesProductAndRanks) {
  struct Bad {
    std::vector<int> k;
    int P;
  };
  for (const Bad& b : {Bad{{3, 3}, 5}, Bad{{4, 2}, 6}, Bad{{7}, 12}, Bad{{2, 2, 2}, 7}}) {
    const std::string prod = std::to_string(product(b.k)), P = std::to_string(b.P);
    try {
      resolve_k({Strategy::Kind::radixk, b.k}, b.P);
      ADD_FAILURE() << "radixk " << to_string(b.k) << " at P=" << b.P << " did not throw";
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(prod), std::string::npos)
          << "message lacks the product " << prod << ": " << msg;
      EXPECT_NE(msg.find(P), std::string::npos) << "message lacks P=" << P << ": " << msg;
    }
  }
}

// Bad k-vectors and bad strategy text throw Error, wherever the check happens (parse or resolve).
void expect_rejected(const std::string& text, int P) {
  EXPECT_THROW(
      {
        const Strategy s = Strategy::parse(text);
        resolve_k(s, P);
      },
      Error)
      << "'" << text << "' at P=" << P;
}

TEST(ResolveK, RejectsBadVectors) {
  for (const std::vector<int>& k :
       {std::vector<int>{4, 1}, std::vector<int>{1, 4}, std::vector<int>{0},
        std::vector<int>{-2, -2}, std::vector<int>{-4}, std::vector<int>{}}) {
    EXPECT_THROW(resolve_k({Strategy::Kind::radixk, k}, 4), Error) << to_string(k);
  }
  for (const char* t :
       {"radixk:", "radixk", "radixk:4,", "radixk:,4", "radixk:4,,1", "radixk:a", "radixk:4;1",
        "radixk:2x2", "radixk:4,1", "radixk:1,4", "radixk:0", "radixk:-2,-2", "radixk:-4",
        "radixk:99999999999999999999", "foo", "bswap:2", "direct:4", "radix:4"})
    expect_rejected(t, 4);
}

TEST(Strategy, ParseAndToStringRoundTrip) {
  for (const char* t :
       {"auto", "bswap", "direct", "root", "radixk:4,2", "radixk:2,3,2", "radixk:16"}) {
    const Strategy s = Strategy::parse(t);
    EXPECT_EQ(s.to_string(), t);
    const Strategy back = Strategy::parse(s.to_string());
    EXPECT_EQ(back.kind, s.kind);
    EXPECT_EQ(back.k, s.k);
  }
  EXPECT_EQ(Strategy::parse("auto").kind, Strategy::Kind::automatic);
  EXPECT_EQ(Strategy::parse("bswap").kind, Strategy::Kind::bswap);
  EXPECT_EQ(Strategy::parse("direct").kind, Strategy::Kind::direct);
  EXPECT_EQ(Strategy::parse("root").kind, Strategy::Kind::root);
  EXPECT_EQ(resolve_k(Strategy::parse("root"), 6), std::vector<int>{6});
  EXPECT_TRUE(resolve_k(Strategy::parse("root"), 1).empty());
  const Strategy r = Strategy::parse("radixk:2,3,2");
  EXPECT_EQ(r.kind, Strategy::Kind::radixk);
  EXPECT_EQ(r.k, (std::vector<int>{2, 3, 2}));
  EXPECT_EQ(Strategy{}.to_string(), "auto");
}

// --- parse_order
// ----------------------------------------------------------------------------------
TEST(ParseOrder, AcceptsPermutations) {
  EXPECT_EQ(parse_order("3,1,0,2", 4), (std::vector<int>{3, 1, 0, 2}));
  EXPECT_EQ(parse_order("0", 1), std::vector<int>{0});
  for (int P = 1; P <= 9; ++P) {
    const std::vector<int> o = random_order(P, 77 + P);
    EXPECT_EQ(parse_order(to_string(o).substr(1, to_string(o).size() - 2), P), o);
  }
}

TEST(ParseOrder, RejectsNonPermutations) {
  for (const char* t : {"0,1,1,2", "0,1,2", "0,1,2,3,4", "0,1,2,4", "1,2,3,4", "-1,0,1,2",
                        "a,b,c,d", "0,,1,2", "0,1,2,", ",0,1,2", "0;1;2;3", "0,1,2,3x"}) {
    EXPECT_THROW(parse_order(t, 4), Error) << "'" << t << "'";
  }
  EXPECT_THROW(parse_order("0,0", 2), Error);
  EXPECT_THROW(parse_order("1", 1), Error);
}

}  // namespace
}  // namespace numacomp
