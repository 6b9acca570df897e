// Helpers shared by numacomp's tests: deterministic per-rank image generators, the over-mode error
// bound, comparisons of an engine output with a ReferenceImage, and a few MPI gathers.
//
// Images are a pure function of (description, content spec, rank): pixel i of rank r depends only
// on (seed, r, i). So every rank can regenerate every other rank's input locally and compute the
// serial reference without any communication, and a failure reproduces from the printed seed.
#pragma once

#include <gtest/gtest.h>
#include <mpi.h>

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/reference.hpp"

namespace numacomp::test {

// Every colour format, narrowest first.
inline constexpr ColorFormat kFormats[] = {ColorFormat::rgba8, ColorFormat::rgba16f,
                                           ColorFormat::rgba32f};

// --- deterministic randomness
// ----------------------------------------------------------------------- splitmix64: a bijective
// 64-bit mixer; good enough for test data and identical everywhere (the standard library's
// distributions are implementation-defined, so they are not used).
std::uint64_t mix64(std::uint64_t x);
std::uint64_t hash_of(std::uint64_t a, std::uint64_t b, std::uint64_t c = 0);

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next();
  double uniform();  // [0, 1], 24 random bits, both ends reachable
  int below(int n);  // [0, n)
  std::uint8_t byte() { return static_cast<std::uint8_t>(next() >> 56); }

 private:
  std::uint64_t state_;
};

// --- images
// -----------------------------------------------------------------------------------------
enum class Content {
  translucent,  // every pixel: alpha uniform in [0,1], colour = alpha * uniform, depth in [0,1]
  opaque,       // every pixel: alpha 1, colour uniform, depth in [0,1]
  empty,        // alpha 0, colour 0, depth +infinity
  sparse,       // translucent with probability `active`, else empty (a quarter of those NaN depth)
  ties,         // translucent colour, depth from a set of 8 values shared by all ranks (so many
                // exact ties between ranks), including +0/-0 and values one ulp apart
};
std::string_view to_string(Content c);
inline constexpr Content kAllContents[] = {Content::translucent, Content::opaque, Content::empty,
                                           Content::sparse, Content::ties};

struct ImageSpec {
  Content content = Content::translucent;
  std::uint64_t seed = 1;
  double active = 0.25;  // sparse only: fraction of active pixels
  std::string to_string() const;
};

// Rank `rank`'s image in desc's format: valid premultiplied colour (each channel <= alpha) exactly
// representable in desc.color; depth only when desc.depth.
Image make_image(const ImageDesc& desc, const ImageSpec& spec, int rank);
// Pixels [range.begin, range.end) of that image only, as a range.size() x 1 image (always, even
// for the full range; for a reference of part of a large image without generating all of it).
Image make_image(const ImageDesc& desc, const ImageSpec& spec, int rank, Range range);
// Pixels [range.begin, range.end) of a view, as a range.size() x 1 view of the same memory.
ConstImageView crop(const ConstImageView& v, Range range);

// The inputs of all `ranks` ranks, spec_of(r) giving rank r's spec.
std::vector<Image> make_images(const ImageDesc& desc, int ranks,
                               const std::function<ImageSpec(int)>& spec_of);
std::vector<ConstImageView> views(const std::vector<Image>& images);

// TileMask flags (runtime/image.hpp) for a w x h image: about half the tiles flagged empty, a pure
// function of (seed, rank).
std::vector<std::uint8_t> tile_flags(std::int64_t w, std::int64_t h, std::uint64_t seed, int rank);
// What flagged-empty tiles stand for: `im` with their pixels empty (colour 0, depth +infinity).
Image without_empty_tiles(const Image& im, const std::vector<std::uint8_t>& flags);

// Fills every byte of colour and depth with `byte` (a sentinel to detect writes).
void fill_bytes(const ImageView& v, std::uint8_t byte);
// True when pixels [r.begin, r.end) of a and b have the same colour bytes and depth bytes (when
// both have depth). Descriptions must match.
bool same_bytes(const ConstImageView& a, const ConstImageView& b, Range r);
// Where same_bytes(a, b, r) fails: the plane, the first differing pixel and how many differ (for
// failure messages; "" when the bytes are the same).
std::string first_difference(const ConstImageView& a, const ConstImageView& b, Range r);
// True when every colour and depth byte of pixels in r equals `byte`.
bool all_bytes(const ConstImageView& v, Range r, std::uint8_t byte);

// --- orders and strategies
// -------------------------------------------------------------------------- A random permutation
// of 0..n-1 that depends only on the seed (so every rank gets the same one).
std::vector<int> random_order(int n, std::uint64_t seed);

// Runs the cases of a random-combination test: NUMACOMP_SOAK_CASES of them (default `cases`) from
// NUMACOMP_SOAK_SEED (default 1), case n drawing from an Rng seeded by (seed, salt, n), with its
// number and the seed in the trace of any failure. Collective: every rank stops after the first
// case that failed on any rank, so that case is the one to reproduce and no rank is left in a
// collective the others have left.
void soak_cases(std::uint64_t cases, std::uint64_t salt,
                const std::function<void(Rng& rng, std::uint64_t n, std::uint64_t seed)>& each);
// Every ordered factorisation of n into factors >= 2 ({{}} for n = 1), e.g. 12 -> [12], [2,6],
// [6,2], [3,4], [4,3], [2,2,3], [2,3,2], [3,2,2].
std::vector<std::vector<int>> factorisations(int n);
std::string to_string(const std::vector<int>& v);  // "[4,2]"

// What every compositing test case states: the image, the mode, the formats in and out, the
// schedule and where the result goes. Each test's Case adds its own fields (and defaults, in its
// constructor).
struct CaseBase {
  std::int64_t width = 16, height = 9;
  Mode mode = Mode::z;
  ColorFormat precision = ColorFormat::rgba32f;  // format composited
  ColorFormat input = ColorFormat::rgba32f;      // format of every rank's input
  ColorFormat output = ColorFormat::rgba32f;     // format of the output image
  bool output_depth = true;                      // output carries depth
  Strategy strategy;
  std::vector<int> order;  // empty = identity
  int root = 0;
  bool gather = true;
  std::string transport = "mpi";

  // The image and how it composites: width x height, mode, precision, output in that precision.
  void image(std::int64_t w, std::int64_t h, Mode m, ColorFormat prec) {
    width = w;
    height = h;
    mode = m;
    precision = prec;
    output = prec;
  }

  // "61x47 mode z precision rgba32f input rgba8 output rgba32f+z strategy auto order [2,0,1]
  // root 0 gather transport mpi"
  std::string base_label() const;
  // The options these fields set (mode, precision, strategy, order, root, gather, transport).
  CompositeOptions base_options() const;
};
// The strategies valid at P ranks: auto, bswap, direct and radixk for every factorisation of P.
std::vector<Strategy> strategies_for(int ranks);
// The same and root, whose plan is new to the executor (its arithmetic is a direct send's: the
// blends of the direct-send piece that the root's visibility position keeps).
std::vector<Strategy> strategies_with_root(int ranks);

// --- tolerances
// ------------------------------------------------------------------------------------- The largest
// error one `over` blend adds to a channel whose exact value lies in [0,1], in [0,1] units (rho_F):
//   rgba8:   out = f + round((255 - fa) b / 255); 255 - fa is exact, the only error is one rounding
//            to nearest of a rational, at most 1/2 unit of 1/255: rho = 1/510.
//   rgba32f: out = fl(f + fl(fl(1 - fa) b)): three roundings with unit roundoff u = 2^-24 of values
//            at most 1, |error| <= u (1 + 3u) + (2u + u^2) <= 3u + 4u^2: rho = 3.01 * 2^-24.
//   rgba16f: the rgba32f computation, then one rounding to half: for values in [0,1] the half ulp
//   is
//            at most 2^-11 (in [1/2, 1)), so half of it is 2^-12: rho = 2^-12 + 3.01 * 2^-24.
double blend_rounding(ColorFormat f);

// Bound on max |engine - reference| per colour channel in over mode at P ranks.
// Every pixel of the result is a binary tree of exactly P - 1 blends of contiguous runs of the
// visibility order (fold, radix-k rounds; blends with an empty accumulator are exact). Write the
// over of runs A (front) and B (back) as c = c_A + tau_A c_B, tau = tau_A tau_B (tau = 1 - alpha).
// A rounding error e in a node's colour reaches the final colour multiplied by the transmittance in
// front of the node's run (<= 1); an error e in its alpha changes the final colour by -e tau_front
// C_behind with C_behind, the composite behind the run, <= 1 (premultiplied colour <= alpha, which
// rounding preserves since every rounding is monotonic). So to first order each blend contributes
// at most 2 rho to a colour channel (rho to alpha) and the whole tree at most 2 (P - 1) rho. The
// second-order terms (an error times an error) are bounded by the same sum times P rho, giving
//   tol(P, F) = 2 (P - 1) rho_F (1 + P rho_F),
// i.e. rgba8 at P = 8: 14/510 (~7 units of 1/255), rgba16f: ~0.0034, rgba32f: ~2.5e-6.
// When the output format differs from the working precision, the final conversion adds one
// rounding of the output format (to nearest: rho of rgba8, 2^-12 for half, 2^-25 for float).
double over_tolerance(int ranks, ColorFormat precision, ColorFormat output);
inline double over_tolerance(int ranks, ColorFormat precision) {
  return over_tolerance(ranks, precision, precision);
}

// --- comparisons with the reference
// -----------------------------------------------------------------
struct Comparison {
  std::int64_t compared = 0;    // pixels compared
  std::int64_t mismatches = 0;  // pixels that failed
  double max_abs = 0;           // max |out - ref| over colour channels
  double mean_signed = 0;       // mean of out - ref over colour channels (compare_within): bias
  std::string first;            // description of the first few failures
  bool ok() const { return mismatches == 0; }
  std::string summary() const;
};

// z mode: pixels of `range` must be bit-exact. The expected colour is the reference value (which
// is exactly representable in `precision`: the reference quantises inputs like the engine) taken
// through the engine's conversion to the output format (rgba8 -> v/255 as float; float -> rgba8 by
// clamp, *255 + 0.5, floor; -> half round to nearest even). Depth (when the output has it) must
// have the bits of float(reference depth).
Comparison compare_exact(const ConstImageView& out, const ReferenceImage& ref, Range range,
                         ColorFormat precision);
// over mode: every colour channel of `range` within `tol` (+ `slack`, for the representation of
// the reference itself) of the reference; depth not compared.
Comparison compare_within(const ConstImageView& out, const ReferenceImage& ref, Range range,
                          double tol, double slack = 1e-12);

// z mode: exact; over mode: within over_tolerance(ranks, precision, out format).
testing::AssertionResult matches_reference(const ConstImageView& out, const ReferenceImage& ref,
                                           Range range, Mode mode, ColorFormat precision,
                                           int ranks);

// Reads channel c (0..3) of pixel i as a double, exactly (rgba8: v / 255 in double).
double channel(const ConstImageView& v, std::int64_t i, int c);

// --- MPI
// ----------------------------------------------------------------------------------------------
int comm_rank(MPI_Comm comm);
int comm_size(MPI_Comm comm);
// The communicator of the MPI tests, this rank in it and its size.
inline MPI_Comm world() {
  return MPI_COMM_WORLD;
}
inline int rank() {
  return comm_rank(world());
}
inline int ranks() {
  return comm_size(world());
}
// Every rank's string, indexed by rank (collective).
std::vector<std::string> allgather_strings(MPI_Comm comm, const std::string& s);
// Every rank's range (collective).
std::vector<Range> allgather_ranges(MPI_Comm comm, Range r);
// Logical and over ranks (collective).
bool all_ranks(MPI_Comm comm, bool v);

}  // namespace numacomp::test
