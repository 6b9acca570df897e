// Radix-k compositing plans as pure data, checkable in one process: no MPI, no globals. A plan is
// computed from the number of ranks P, a k-vector and a visibility order, and says for every rank
// and round its group, the pixel range it holds, and the piece of that range each member keeps.
//
// Virtual ranks. Visibility position i (0 = front) belongs to rank order[i]. If the k-vector
// multiplies to P' < P ("folding"), the first P - P' adjacent position pairs (2j, 2j+1) fold first:
// position 2j+1 sends its whole image to position 2j, which blends it behind its own. The P'
// survivors, in visibility order, are virtual ranks 0..P'-1.
//
// Rounds. In round i (stride s = k_0 ... k_{i-1}) virtual rank v's group is the k_i virtual ranks
// that differ from v only in digit d = (v / s) % k_i. Every member holds the same range; it is cut
// into k_i near-equal contiguous pieces and member d keeps piece d, receiving piece d of every
// other member. Because the lowest digit varies first, every group is a contiguous run of
// visibility order (round 1 merges runs of length 1, round i runs of length s), listed front to
// back, which is what ordered blending needs; and with a locality order, round 1 groups are
// topology neighbours.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace numacomp {

struct Range {
  std::int64_t begin = 0;
  std::int64_t end = 0;
  std::int64_t size() const { return end - begin; }
  bool empty() const { return end <= begin; }
  bool operator==(const Range&) const = default;
};

// The pixels a and b share (empty, at the later begin, when they share none).
inline Range intersect(Range a, Range b) {
  const std::int64_t begin = std::max(a.begin, b.begin);
  return {begin, std::max(begin, std::min(a.end, b.end))};
}

// The strategy a user asks for. `auto` and `bswap` may fold; an explicit radixk k-vector must
// multiply to P exactly. `root`: one round in which every rank gives its whole image to the
// gathering root, which blends them all (k = [P], the root keeping every pixel): the fewest
// synchronisations a frame can have, at the price of the root doing every blend.
struct Strategy {
  enum class Kind { automatic, bswap, direct, radixk, root };
  Kind kind = Kind::automatic;
  std::vector<int> k;  // only for radixk

  static Strategy parse(std::string_view s);  // "auto", "bswap", "direct", "radixk:4,2"
  std::string to_string() const;
};

// Resolves a strategy to the k-vector used at P ranks (product P' with P/2 <= P' <= P).
// Throws Error with a clear message for an invalid k-vector. P = 1 gives an empty vector.
std::vector<int> resolve_k(const Strategy& s, int ranks);

struct Round {
  std::vector<int> group;     // actual ranks, front to back
  int position = 0;           // this rank's index in group; it keeps pieces[position]
  Range input;                // the range held (identical for all members) before the round
  std::vector<Range> pieces;  // pieces[d] is kept by group[d]; they tile `input` in order
};

struct RankPlan {
  enum class Fold { none, send, receive };
  Fold fold = Fold::none;
  int fold_peer = -1;     // send: the front partner that receives; receive: the partner behind us
  int virtual_rank = -1;  // -1 for ranks that folded away
  std::vector<Round> rounds;
  Range result;  // range held after the last round (empty for fold senders)
};

struct Plan {
  int ranks = 0;
  std::int64_t pixels = 0;
  std::vector<int> k;
  std::vector<int> order;          // order[i] = rank at visibility position i
  std::vector<int> virtual_ranks;  // virtual rank -> actual rank
  std::vector<RankPlan> rank;      // indexed by actual rank

  int rounds() const { return static_cast<int>(k.size()); }
  // Whether one round of every rank leaves every pixel with one of them: make_root_plan's plan,
  // or a direct send of fewer pixels than ranks that happens to (an ordinary direct send splits
  // the image among all of them).
  bool onto_root() const;
  // Human-readable, line-oriented dump; parse_plan reads it back exactly, so a plan can be diffed
  // in a test, shown to a user and replayed.
  std::string to_text() const;
  // Checks the invariants every consumer relies on; throws Error describing the first violation.
  void validate() const;
};

// The plan's blends at each pixel, as a pass that reads every rank's pixel at once must make them
// to give the plan's result bit for bit: the pixels fall into segments (the last round's pieces),
// and at every pixel of a segment the same blends run, in order, over one value per rank (its
// input pixel, indexed by actual rank). A blend sets value `into` to from OP into (front) or
// into OP from (behind), as the fold and the rounds blend `from`'s piece into `into`'s
// accumulator; the result is value `result` after the last blend. P - 1 blends per segment.
struct PlanProgram {
  struct Blend {
    int into = 0, from = 0;
    bool front = false;
  };
  struct Segment {
    Range pixels;
    std::vector<Blend> blends;
    int result = 0;
  };
  int ranks = 0;
  std::vector<Segment> segments;  // the non-empty ones, tiling [0, pixels) in order
  // The plan's visibility order (front first). Every blend is between a front and a back run of
  // it, so where blends are depth tests won by the front on ties, they give the nearest depth
  // and, among equal ones, the front-most rank's: z and depth mode need only this order.
  std::vector<int> order;
};
PlanProgram plan_program(const Plan& plan);

// Builds the plan. `order` is a permutation of 0..ranks-1 (empty means identity). Requires
// prod(k) = P' with P' <= ranks <= 2 P'.
Plan make_plan(int ranks, const std::vector<int>& k, const std::vector<int>& order,
               std::int64_t pixels);
// The plan of Strategy::Kind::root: one round, every rank in one group in visibility order, the
// member `root` keeping the whole range and every other member an empty piece (so it receives
// nothing, blends nothing and holds no result). One rank: no rounds.
Plan make_root_plan(int ranks, const std::vector<int>& order, std::int64_t pixels, int root);
// Whether Strategy auto takes make_root_plan's plan, for ranks of one host that outnumber its
// cores (HostShape::crowded, runtime/hosts.hpp) and gather onto one root: when one image in the
// working format, pixels * bytes_per_pixel, is below kRootPlanImageBytes. Such ranks take turns on
// the cores, so every step that waits on other ranks (each round, the gather, the agreement that
// the root plan needs not) costs tens of microseconds; below that size the root blends every
// image in less time than the steps it saves. Measured on 2 cores (3, 4, 5 and 8 ranks, z mode
// with rgba8 and over mode with rgba32f colour): the root plan is faster up to 0.5 MiB an image
// (0.8 MiB at 3 and 8 ranks) and level or slower beyond; with a core for every rank the rounds
// mostly win.
inline constexpr std::int64_t kRootPlanImageBytes = 256 * 1024;
bool root_plan_pays(int ranks, std::int64_t pixels, int bytes_per_pixel);
// make_root_plan for Strategy::Kind::root, make_plan with resolve_k's k-vector otherwise.
Plan plan_for(const Strategy& s, int ranks, const std::vector<int>& order, std::int64_t pixels,
              int root);
Plan parse_plan(std::string_view text);

// The order [0, 1, ..., n-1], and a parser for "3,1,0,2" that checks it is a permutation of 0..n-1.
std::vector<int> identity_order(int n);
std::vector<int> parse_order(std::string_view s, int ranks);

// "2,2,2" (or with another separator): how plans, k-vectors and orders print.
std::string join_ints(const std::vector<int>& v, std::string_view sep = ",");

// Splits r into k near-equal contiguous pieces (the first r.size() % k pieces one pixel longer).
std::vector<Range> split_range(Range r, int k);

}  // namespace numacomp
