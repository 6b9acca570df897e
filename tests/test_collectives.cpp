// Collective compositing under mpirun (registered at P = 1, 2, 3, 4, 5, 8): every strategy valid
// for P, both modes, every precision, several visibility orders, roots, transports and image
// sizes, gathered and distributed, against the serial float64 reference.
//
// Inputs are a pure function of (seed, rank, pixel) (test_util.hpp), so each rank regenerates every
// rank's input and computes the reference locally; no communication is involved in checking.
// Tolerances: z mode is bit-exact (colour bits and depth bits: it only selects fragments). over
// mode is within test::over_tolerance(P, precision, output format), derived in test_util.hpp:
//   tol(P, F) = 2 (P - 1) rho_F (1 + P rho_F), rho_rgba8 = 1/510 (half a unit of 1/255, one
//   rounding per blend; saturation never triggers for valid premultiplied input),
//   rho_rgba16f = 2^-12 + 3.01 * 2^-24 (half ulp of a value in [0,1] after a float blend),
//   rho_rgba32f = 3.01 * 2^-24 (three float roundings),
// because every result pixel is a tree of P - 1 blends, each rounding once to F, whose colour
// error reaches the result scaled by a transmittance <= 1 and whose alpha error multiplies a back
// colour <= 1. A different output format adds one rounding of that format.
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Content;
using test::ImageSpec;

using test::kFormats;
constexpr Mode kModes[] = {Mode::z, Mode::over};

using test::rank;
using test::ranks;
using test::world;

struct Case : test::CaseBase {
  bool input_depth = true;  // inputs carry depth (always in z mode)
  std::function<ImageSpec(int)> spec_of = [](int) { return ImageSpec{}; };
  bool repeat = true;  // composite twice and require identical bits
  bool decoy = false;  // gather: non-root ranks pass a full output, which must stay untouched

  Case() {
    width = height = 1;
    output_depth = false;
  }
  std::string label() const {
    std::ostringstream s;
    s << base_label() << (input_depth ? " input+z" : "") << " inputs:";
    for (int r = 0; r < ranks(); ++r) s << " " << spec_of(r).to_string();
    return s.str();
  }
};

CompositeOptions options_of(const Case& c) {
  return c.base_options();
}

// The case's Compositor with `opts` (collective); null, with a failure, when it throws. The ranks
// agree on the error, so all of them get null.
std::unique_ptr<Compositor> make_compositor(const Case& c, const CompositeOptions& opts) {
  try {
    return std::make_unique<Compositor>(world(), c.width, c.height, opts);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "Compositor threw: " << e.what();
    return nullptr;
  }
}

ImageDesc input_desc(const Case& c) {
  return {c.width, c.height, c.input, c.mode == Mode::z || c.input_depth};
}

Image input_of(const Case& c, int r) {
  return test::make_image(input_desc(c), c.spec_of(r), r);
}

// The pixels this rank checks: the whole image on the gathering root, owned() when distributed.
Range needed(const Case& c, const Compositor& comp) {
  if (c.gather) return rank() == c.root ? Range{0, c.width * c.height} : Range{};
  return comp.owned();
}

// The reference over `need` only (as a need.size() x 1 image), from
// every rank's regenerated input: for a large image a rank never generates more than it checks.
ReferenceImage reference_of(const Case& c, Range need) {
  if (need.empty()) return {};
  std::vector<Image> parts;
  for (int r = 0; r < ranks(); ++r)
    parts.push_back(test::make_image(input_desc(c), c.spec_of(r), r, need));
  return reference_composite(test::views(parts), c.mode, c.order, c.precision);
}

// Bytes the plan moves in one frame before the gather, summed over ranks: fold senders move N
// pixels each, and round i moves (k_i - 1) N prod_{j>i} k_j pixels (see test_plan.cpp); a pixel is
// the working colour plus, in z mode, a float depth.
std::uint64_t plan_bytes(const Plan& p, const CompositeOptions& o) {
  const std::uint64_t px = bytes_per_pixel(o.precision) + (o.mode == Mode::z ? sizeof(float) : 0);
  int Pv = 1;
  for (int k : p.k) Pv *= k;
  std::uint64_t pixels = static_cast<std::uint64_t>(p.ranks - Pv) * p.pixels;
  int after = Pv;
  for (int k : p.k) {
    after /= k;
    pixels += static_cast<std::uint64_t>(k - 1) * p.pixels * after;
  }
  return pixels * px;
}

// Bytes this rank sends over pure message passing before the gather.
std::uint64_t rank_plan_bytes(const Plan& p, int r, const CompositeOptions& o) {
  const std::uint64_t px = bytes_per_pixel(o.precision) + (o.mode == Mode::z ? sizeof(float) : 0);
  const RankPlan& rp = p.rank[r];
  std::uint64_t pixels = rp.fold == RankPlan::Fold::send ? p.pixels : 0;
  for (const Round& rd : rp.rounds) pixels += rd.input.size() - rd.pieces[rd.position].size();
  return pixels * px;
}

constexpr std::uint8_t kSentinel = 0xa5;

// The largest over-mode error and bias seen per working precision, and the bound checked, printed
// once at the end (how tight the derived tolerance is); observe() also checks the bias.
struct Observed {
  double max_abs[3] = {0, 0, 0};
  double bias[3] = {0, 0, 0};  // largest |mean signed error| of a result of >= 1000 pixels
  double tol[3] = {0, 0, 0};
};
Observed observed;

class ReportObserved : public testing::Environment {
 public:
  void TearDown() override {
    double v[9];
    for (int f = 0; f < 3; ++f)
      v[f] = observed.max_abs[f], v[3 + f] = observed.bias[f], v[6 + f] = observed.tol[f];
    MPI_Allreduce(MPI_IN_PLACE, v, 9, MPI_DOUBLE, MPI_MAX, world());
    if (rank() != 0) return;
    for (int f = 0; f < 3; ++f)
      if (v[6 + f] > 0)
        std::printf(
            "over mode at P=%d, %s: max |error| %.3g, bound %.3g (%.0f%% of it); "
            "largest |bias| %.3g (%.1f%% of the bound)\n",
            ranks(), std::string(to_string(kFormats[f])).c_str(), v[f], v[6 + f],
            100.0 * v[f] / v[6 + f], v[3 + f], 100.0 * v[3 + f] / v[6 + f]);
  }
};
testing::Environment* const report_observed = testing::AddGlobalTestEnvironment(new ReportObserved);

void observe(const Case& c, const ConstImageView& out, const ReferenceImage& ref, Range r) {
  if (c.mode != Mode::over || c.output != c.precision) return;
  const int f = static_cast<int>(c.precision);
  const double tol = test::over_tolerance(ranks(), c.precision);
  const test::Comparison cmp = test::compare_within(out, ref, r, tol);
  observed.max_abs[f] = std::max(observed.max_abs[f], cmp.max_abs);
  if (cmp.compared >= 1000) {
    observed.bias[f] = std::max(observed.bias[f], std::fabs(cmp.mean_signed));
    // Rounding to nearest is unbiased, so over >= 4000 channel values the mean signed error is a
    // tiny fraction of the bound (observed <= 1%; a standard deviation is ~0.3% at P = 2).
    // Truncation would bias every blend by half a unit, about half the bound.
    EXPECT_LE(std::fabs(cmp.mean_signed), 0.05 * tol)
        << "over mode is biased: mean signed error " << cmp.mean_signed << " (bound " << tol << ")";
  }
  observed.tol[f] = tol;
}

// Checks one composite result on this rank against reference_of(c, needed(c, comp)). Returns
// the range that was checked.
Range check_result(const Case& c, const Compositor& comp, const ImageView& out,
                   const ReferenceImage& ref) {
  const std::int64_t N = c.width * c.height;
  if (c.gather) {
    if (rank() != c.root || N == 0) return {};
    const ConstImageView all = test::crop(out, {0, N});  // N x 1, like the reference
    EXPECT_TRUE(test::matches_reference(all, ref, {0, N}, c.mode, c.precision, ranks()));
    observe(c, all, ref, {0, N});
    if (c.mode == Mode::over && c.output_depth) {
      bool inf = true;
      for (std::int64_t i = 0; i < N; ++i) inf = inf && out.depth()[i] == kEmptyDepth;
      EXPECT_TRUE(inf) << "over mode writes +infinity into an output depth plane";
    }
    return {0, N};
  }
  const Range own = comp.owned();
  EXPECT_EQ(own, comp.plan().rank[rank()].result);
  if (!own.empty()) {
    const ConstImageView mine = test::crop(out, own);  // pixel numbers below are relative to own
    EXPECT_TRUE(test::matches_reference(mine, ref, {0, own.size()}, c.mode, c.precision, ranks()))
        << "owned range [" << own.begin << ", " << own.end << ")";
    observe(c, mine, ref, {0, own.size()});
  }
  EXPECT_TRUE(test::all_bytes(out, {0, own.begin}, kSentinel)) << "written outside owned()";
  EXPECT_TRUE(test::all_bytes(out, {own.end, N}, kSentinel)) << "written outside owned()";
  return own;
}

void run_case(const Case& c) {
  SCOPED_TRACE(c.label());
  const std::int64_t N = c.width * c.height;
  const CompositeOptions opts = options_of(c);
  const std::unique_ptr<Compositor> comp = make_compositor(c, opts);
  if (!comp) return;
  const int me = rank();
  if (c.strategy.kind == Strategy::Kind::automatic &&
      comp->plan().k != resolve_k(c.strategy, ranks())) {
    // A small frame among ranks that share cores goes onto the gathering root (root_plan_pays).
    EXPECT_TRUE(c.gather);
    EXPECT_LT(N * 4, kRootPlanImageBytes);  // at least 4 bytes a pixel
    EXPECT_EQ(comp->plan().rank[static_cast<std::size_t>(c.root)].result, (Range{0, N}));
  } else {
    EXPECT_EQ(comp->plan().k, resolve_k(c.strategy, ranks()));
  }
  EXPECT_EQ(comp->options().order, c.order.empty() ? identity_order(ranks()) : c.order);
  EXPECT_EQ(comp->working_desc(), (ImageDesc{c.width, c.height, c.precision, c.mode == Mode::z}));

  const Image input = input_of(c, me);
  const Image input_copy = input;
  const ReferenceImage ref = reference_of(c, needed(c, *comp));

  const bool has_output = !c.gather || me == c.root;
  const bool decoy = c.gather && me != c.root && c.decoy;
  const ImageDesc out_desc{c.width, c.height, c.output, c.output_depth};
  Image out1, out2;
  if (has_output || decoy) {
    out1 = Image(out_desc);
    out2 = Image(out_desc);
    test::fill_bytes(out1.view(), kSentinel);
    test::fill_bytes(out2.view(), kSentinel);
  }
  FrameStats st;
  try {
    st = comp->composite(input, has_output || decoy ? out1.view() : ImageView());
  } catch (const std::exception& e) {
    ADD_FAILURE() << "composite threw: " << e.what();
    return;
  }
  EXPECT_TRUE(test::same_bytes(input, input_copy, {0, N})) << "the input was modified";
  Range checked;
  if (has_output) checked = check_result(c, *comp, out1.view(), ref);
  if (decoy) {
    EXPECT_TRUE(test::all_bytes(out1, {0, N}, kSentinel))
        << "a non-root rank's output was written although the result is gathered on the root";
  }

  // Traffic: the plan's formulas, summed over ranks (transport-independent: a memory peer counts
  // what it reads, a message peer what it sends); per rank under pure message passing.
  const FrameStats total = reduce_stats(world(), st);
  if (!c.gather) {
    EXPECT_EQ(total.bytes_sent, plan_bytes(comp->plan(), opts));
    if (c.transport == "mpi") {
      EXPECT_EQ(st.bytes_sent, rank_plan_bytes(comp->plan(), me, opts));
    }
  } else {
    EXPECT_GE(total.bytes_sent, plan_bytes(comp->plan(), opts));
  }
  EXPECT_GE(st.composite_ms, 0.0);
  EXPECT_GE(st.gather_ms, 0.0);

  // Owned ranges of the distributed result tile the image.
  if (!c.gather) {
    std::vector<Range> all = test::allgather_ranges(world(), comp->owned());
    std::erase_if(all, [](const Range& r) { return r.empty(); });
    std::sort(all.begin(), all.end(),
              [](const Range& a, const Range& b) { return a.begin < b.begin; });
    std::int64_t at = 0;
    for (const Range& r : all) {
      EXPECT_EQ(r.begin, at) << "owned ranges do not tile the image";
      at = r.end;
    }
    EXPECT_EQ(at, N) << "owned ranges do not cover the image";
  }

  if (c.repeat) {
    try {
      comp->composite(input, has_output ? out2.view() : ImageView());
    } catch (const std::exception& e) {
      ADD_FAILURE() << "second composite threw: " << e.what();
      return;
    }
    if (has_output) {
      EXPECT_TRUE(test::same_bytes(out1, out2, checked))
          << "a repeated run of the same strategy gave different bits";
    }
  }
}

std::vector<int> order_variant(int variant, std::uint64_t seed) {
  switch (variant % 4) {
    case 0:
      return {};
    case 1:
      return test::random_order(ranks(), seed);
    case 2:
      return identity_order(ranks());
    default: {
      std::vector<int> o = identity_order(ranks());
      std::reverse(o.begin(), o.end());
      return o;
    }
  }
}

const char* const kTransports[] = {"mpi", "shm", ""};

// Every strategy x mode x precision x small size; the other dimensions (order, root, gather,
// input format, transport, per-rank content) rotate with the case number so that each value
// meets each other value many times without a full cross product.
TEST(Collectives, EveryStrategyModeAndPrecision) {
  const std::pair<int, int> sizes[] = {{1, 1}, {1, 13}, {7, 3}, {64, 48}};
  int n = 0;
  for (const Strategy& s : test::strategies_with_root(ranks()))
    for (Mode mode : kModes)
      for (ColorFormat prec : kFormats)
        for (auto [w, h] : sizes) {
          Case c;
          c.image(w, h, mode, prec);
          c.output_depth = mode == Mode::z && n % 5 != 0;
          c.input = n % 3 == 0 ? prec : kFormats[(n / 3) % 3];
          c.input_depth = mode == Mode::z || n % 2 == 0;
          c.strategy = s;
          c.order = order_variant(n, 7000 + n);
          c.root = (n / 2) % 2 ? ranks() - 1 : 0;
          c.gather = (n / 4) % 2 == 0;
          c.transport = kTransports[(n / 3) % 3];
          c.decoy = n % 3 == 1;
          const int base = n;
          c.spec_of = [base](int r) {
            return ImageSpec{test::kAllContents[(r + base) % 5],
                             static_cast<std::uint64_t>(100 * base + 1), 0.3};
          };
          run_case(c);
          ++n;
        }
}

// The 509x503 image for a few cases only, so the suite stays fast.
TEST(Collectives, LargeImage) {
  const std::vector<Strategy> strategies = test::strategies_for(ranks());
  int n = 0;
  for (Mode mode : kModes)
    for (ColorFormat prec : kFormats) {
      Case c;
      c.image(509, 503, mode, prec);
      c.input = ColorFormat::rgba32f;
      c.output_depth = mode == Mode::z;
      c.strategy = strategies[(n * 3 + 1) % strategies.size()];
      c.order = order_variant(n + 1, 9100 + n);
      c.root = n % 2 ? ranks() - 1 : 0;
      c.gather = n % 3 != 2;
      c.transport = kTransports[n % 3];
      c.repeat = n % 2 == 0;
      c.spec_of = [n](int r) {
        const Content kinds[] = {Content::translucent, Content::sparse, Content::ties,
                                 Content::opaque};
        return ImageSpec{kinds[(r + n) % 4], static_cast<std::uint64_t>(5000 + n), 0.4};
      };
      run_case(c);
      ++n;
    }
}

// Every rank with the same content kind: all empty, all opaque, all sparse, all ties.
TEST(Collectives, UniformContent) {
  int n = 0;
  for (Content kind : test::kAllContents)
    for (Mode mode : kModes)
      for (ColorFormat prec : {ColorFormat::rgba8, ColorFormat::rgba32f}) {
        Case c;
        c.image(64, 48, mode, prec);
        c.output_depth = mode == Mode::z;
        c.input = prec;
        c.strategy = n % 2 ? Strategy{Strategy::Kind::bswap, {}} : Strategy{};
        c.order = order_variant(n, 300 + n);
        c.gather = n % 3 != 1;
        c.root = n % 4 == 3 ? ranks() - 1 : 0;
        c.transport = kTransports[n % 3];
        c.spec_of = [kind, n](int) {
          return ImageSpec{kind, static_cast<std::uint64_t>(40 + n), 0.1};
        };
        c.repeat = false;
        run_case(c);
        ++n;
      }
}

// An output format other than the working precision: one conversion at the end.
TEST(Collectives, OutputFormatDiffersFromPrecision) {
  struct F {
    Mode mode;
    ColorFormat precision, output;
  };
  const F cases[] = {{Mode::z, ColorFormat::rgba8, ColorFormat::rgba32f},
                     {Mode::z, ColorFormat::rgba16f, ColorFormat::rgba32f},
                     {Mode::z, ColorFormat::rgba32f, ColorFormat::rgba16f},
                     {Mode::z, ColorFormat::rgba32f, ColorFormat::rgba8},
                     {Mode::over, ColorFormat::rgba32f, ColorFormat::rgba8},
                     {Mode::over, ColorFormat::rgba16f, ColorFormat::rgba8},
                     {Mode::over, ColorFormat::rgba8, ColorFormat::rgba32f},
                     {Mode::over, ColorFormat::rgba8, ColorFormat::rgba16f}};
  int n = 0;
  for (const F& f : cases)
    for (bool gather : {true, false}) {
      Case c;
      c.width = 21;
      c.height = 5;
      c.mode = f.mode;
      c.precision = f.precision;
      c.output = f.output;
      c.output_depth = f.mode == Mode::z || n % 4 == 1;  // over mode with a depth plane too
      c.input = ColorFormat::rgba32f;
      c.order = order_variant(n + 1, 600 + n);
      c.gather = gather;
      c.root = n % 2 ? ranks() - 1 : 0;
      c.transport = kTransports[n % 3];
      c.spec_of = [n](int r) {
        return ImageSpec{r % 2 ? Content::ties : Content::translucent,
                         static_cast<std::uint64_t>(70 + n)};
      };
      run_case(c);
      ++n;
    }
}

// One Compositor, several frames: buffers are reused, and each frame must match its own reference
// (a full frame followed by an empty one catches stale data).
TEST(Collectives, FramesReuseTheCompositor) {
  const Content frames[] = {Content::opaque, Content::empty, Content::sparse, Content::ties};
  for (Mode mode : kModes)
    for (bool gather : {true, false})
      for (const char* transport : {"mpi", "shm"}) {
        Case c;
        c.image(33, 17, mode, mode == Mode::z ? ColorFormat::rgba8 : ColorFormat::rgba16f);
        c.output_depth = mode == Mode::z;
        c.input = ColorFormat::rgba32f;
        c.order = test::random_order(ranks(), 4242);
        c.gather = gather;
        c.root = ranks() - 1;
        c.transport = transport;
        SCOPED_TRACE(c.label());
        const CompositeOptions opts = options_of(c);
        const std::unique_ptr<Compositor> comp = make_compositor(c, opts);
        if (!comp) continue;
        const bool has_output = !gather || rank() == c.root;
        Image out(ImageDesc{c.width, c.height, c.output, c.output_depth});
        for (int f = 0; f < 4; ++f) {
          SCOPED_TRACE("frame " + std::to_string(f));
          c.spec_of = [&frames, f](int r) {
            return ImageSpec{r % 3 == 1 ? Content::translucent : frames[f],
                             static_cast<std::uint64_t>(900 + f), 0.2};
          };
          const Image input = input_of(c, rank());
          const ReferenceImage ref = reference_of(c, needed(c, *comp));
          test::fill_bytes(out.view(), kSentinel);
          FrameStats st;
          try {
            st = comp->composite(input, has_output ? out.view() : ImageView());
          } catch (const std::exception& e) {
            ADD_FAILURE() << "composite threw: " << e.what();
            break;
          }
          if (has_output) check_result(c, *comp, out.view(), ref);
          // reduce_stats: max of the timings, sum of the bytes.
          const FrameStats total = reduce_stats(world(), st);
          double t[2] = {st.composite_ms, st.gather_ms};
          MPI_Allreduce(MPI_IN_PLACE, t, 2, MPI_DOUBLE, MPI_MAX, world());
          unsigned long long b = st.bytes_sent;
          MPI_Allreduce(MPI_IN_PLACE, &b, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, world());
          EXPECT_EQ(total.composite_ms, t[0]);
          EXPECT_EQ(total.gather_ms, t[1]);
          EXPECT_EQ(total.bytes_sent, b);
          if (!gather) {
            EXPECT_EQ(total.bytes_sent, plan_bytes(comp->plan(), opts));
          }
        }
      }
}

// Images without pixels are valid: nothing moves, nothing is written, nobody hangs.
TEST(Collectives, ZeroPixels) {
  for (auto [w, h] :
       {std::pair<int, int>{0, 0}, std::pair<int, int>{0, 5}, std::pair<int, int>{4, 0}})
    for (Mode mode : kModes)
      for (bool gather : {true, false}) {
        Case c;
        c.width = w;
        c.height = h;
        c.mode = mode;
        c.gather = gather;
        c.output_depth = mode == Mode::z;
        c.strategy = Strategy{Strategy::Kind::bswap, {}};
        c.order = test::random_order(ranks(), 3);
        run_case(c);
      }
}

// Several compositors alive at once on one communicator (each duplicates it) do not interfere.
TEST(Collectives, InterleavedCompositors) {
  Case a, b;
  a.width = b.width = 16;
  a.height = b.height = 9;
  a.mode = Mode::z;
  b.mode = Mode::over;
  a.output_depth = true;
  b.precision = b.output = ColorFormat::rgba8;
  b.order = test::random_order(ranks(), 31);
  b.strategy = Strategy{Strategy::Kind::direct, {}};
  a.spec_of = [](int r) { return ImageSpec{Content::ties, 8}; };
  b.spec_of = [](int r) { return ImageSpec{Content::translucent, 9}; };
  Compositor ca(world(), a.width, a.height, options_of(a));
  Compositor cb(world(), b.width, b.height, options_of(b));
  for (int f = 0; f < 2; ++f)
    for (const Case* c : {&a, &b}) {
      SCOPED_TRACE(c->label());
      Compositor& comp = c == &a ? ca : cb;
      const ReferenceImage ref = reference_of(*c, needed(*c, comp));
      Image out(ImageDesc{c->width, c->height, c->output, c->output_depth});
      comp.composite(input_of(*c, rank()), rank() == 0 ? out.view() : ImageView());
      if (rank() == 0) check_result(*c, comp, out.view(), ref);
    }
}

// The result part rooted on rank `me` (index -1 when none): its number, first working row and
// rows.
struct MyPart {
  int index = -1;
  std::int64_t start = 0, rows = 0;
};
MyPart my_part(const CompositeOptions& o, int me) {
  MyPart m;
  std::int64_t at = 0;
  for (std::size_t i = 0; i < o.parts.size(); at += o.parts[i].rows, ++i)
    if (o.parts[i].root == me) m = {static_cast<int>(i), at, o.parts[i].rows};
  return m;
}

// Rank 0's whole result to every rank.
void broadcast_result(Image& all) {
  const ImageDesc d = all.desc();
  const std::size_t cbytes = static_cast<std::size_t>(d.pixels()) * bytes_per_pixel(d.color);
  MPI_Bcast(all.view().color(), static_cast<int>(cbytes), MPI_BYTE, 0, world());
  if (d.depth) MPI_Bcast(all.view().depth(), static_cast<int>(d.pixels()), MPI_FLOAT, 0, world());
}

// Rows (colour or depth) of part `m` in `out` that differ from the whole result's rows they hold:
// part row j is working row m.start + j, image row row_order[m.start + j].
std::int64_t rows_differing(const ImageView& out, const Image& all, const MyPart& m,
                            const std::vector<std::int64_t>& row_order, bool depth) {
  const std::int64_t w = all.desc().width;
  const std::size_t bpp = bytes_per_pixel(out.desc().color);
  std::int64_t wrong = 0;
  for (std::int64_t j = 0; j < m.rows; ++j) {
    const std::int64_t v = m.start + j;
    const std::int64_t y = row_order.empty() ? v : row_order[static_cast<std::size_t>(v)];
    wrong += std::memcmp(out.color() + j * w * bpp, all.view().color() + y * w * bpp, w * bpp) != 0;
    if (depth)
      wrong += std::memcmp(out.depth() + j * w, all.view().depth() + y * w, w * sizeof(float)) != 0;
  }
  return wrong;
}

// After a frame: a rank that roots no part left its decoy output alone; a part's root holds its
// rows of the whole result.
void check_part(const ImageView& out, const Image& decoy, const Image& all, const MyPart& m,
                const std::vector<std::int64_t>& row_order, bool depth, int frame) {
  if (m.index < 0) {
    EXPECT_TRUE(test::all_bytes(decoy, {0, decoy.desc().pixels()}, kSentinel))
        << "a rank that roots no part had its output written";
    return;
  }
  EXPECT_EQ(rows_differing(out, all, m, row_order, depth), 0)
      << "rows of part " << m.index << " differ from the whole result (frame " << frame << ")";
}

// Result parts: each band of working rows lands on its own root, in one collective. A part's
// output row j holds working row (band start + j), which is image row row_order[band start + j];
// the same composite gathered whole on one root (checked against the reference) gives the bytes
// every part must equal, z and over mode alike (the same plan blends the same pixels). Rotates
// through transports, encodings, lent results and part layouts: one part, parts with no rows, more
// parts than the plan has pieces, and a random row order.
TEST(Collectives, PartsGatherBandsOntoTheirRoots) {
  const int P = ranks(), me = rank();
  const std::pair<int, int> sizes[] = {{13, 17}, {40, 24}};
  int n = 0;
  for (const auto& [w, h] : sizes)
    for (const Mode mode : kModes)
      for (int layout = 0; layout < 4; ++layout, ++n) {
        const ColorFormat prec = n % 2 ? ColorFormat::rgba8 : ColorFormat::rgba32f;
        Case c;
        c.image(w, h, mode, prec);
        c.output_depth = mode == Mode::z;
        c.transport = kTransports[n % 3];
        c.order = order_variant(n, 7 + n);
        c.spec_of = [n](int r) {
          return ImageSpec{r % 2 ? Content::sparse : Content::translucent,
                           static_cast<std::uint64_t>(n + 3), 0.4};
        };
        CompositeOptions base = options_of(c);
        base.encoding = n % 2 ? Encoding::sparse : Encoding::dense;
        test::Rng rng(100 + n);
        if (layout >= 2) {  // a random row order
          base.row_order.resize(static_cast<std::size_t>(h));
          std::iota(base.row_order.begin(), base.row_order.end(), 0);
          for (int i = h - 1; i > 0; --i)
            std::swap(base.row_order[i], base.row_order[rng.below(i + 1)]);
        }
        CompositeOptions opts = base;
        opts.lend_result = n % 3 == 1;
        // Parts: their rows and roots (distinct ranks, from the last down).
        std::vector<std::int64_t> rows;
        switch (layout) {
          case 0:
            rows = {h};
            break;
          case 1:
            rows = {h / 3, 0, h - h / 3};
            break;
          default: {
            const int parts = std::min(P, 1 + layout);
            for (int i = 0, left = h; i < parts; ++i) {
              const int r = i + 1 == parts ? left : std::min(left, 1 + rng.below(h / parts + 1));
              rows.push_back(r);
              left -= r;
            }
          }
        }
        if (static_cast<int>(rows.size()) > P) rows = {h};
        for (std::size_t i = 0; i < rows.size(); ++i)
          opts.parts.push_back({rows[i], P - 1 - static_cast<int>(i)});
        SCOPED_TRACE(c.label() + " parts " + std::to_string(opts.parts.size()) + " layout " +
                     std::to_string(layout) + (opts.lend_result ? " lent" : "") +
                     (base.encoding == Encoding::sparse ? " sparse" : " dense"));

        // The whole result on rank 0, against the reference.
        Compositor whole(world(), w, h, base);
        const Image input = input_of(c, me);
        const ImageDesc od{w, h, c.output, c.output_depth};
        Image all(od);
        whole.composite(input, me == 0 ? all.view() : ImageView());
        if (me == 0) {
          const ReferenceImage ref = reference_of(c, {0, w * h});
          EXPECT_TRUE(test::matches_reference(test::crop(all.view(), {0, w * h}), ref, {0, w * h},
                                              mode, prec, P));
        }
        // Rank 0 sends the whole result to every rank, which checks its part against it.
        broadcast_result(all);

        Compositor comp(world(), w, h, opts);
        const MyPart mine = my_part(opts, me);
        const std::int64_t my_rows = mine.rows;
        const ImageDesc pd{w, my_rows, c.output, c.output_depth};
        Image own(pd), decoy(od);
        test::fill_bytes(own.view(), kSentinel);
        test::fill_bytes(decoy.view(), kSentinel);
        for (int frame = 0; frame < 2; ++frame) {
          ImageView out = mine.index < 0 ? decoy.view() : own.view();
          if (mine.index >= 0 && opts.lend_result) {
            out = comp.result_buffer();
            EXPECT_EQ(out.desc().height, my_rows);
            if (!c.output_depth)
              out = ImageView(ImageDesc{w, my_rows, prec, false}, out.color(), nullptr);
          }
          comp.composite(input, out);
          check_part(out, decoy, all, mine, base.row_order, c.output_depth, frame);
        }
      }
}

// Random combinations of result parts with the other options at once: row orders (random, or a
// grid's columns stacked as the IceT layer stacks them), a narrower wire, opaque colour, dense and
// sparse pieces, lent results, lent framebuffers, threads, every strategy, order and transport. The
// oracle is the same composite gathered whole on rank 0 by a compositor without parts, dense,
// one thread, from a copied input (itself checked against the reference where the reference is
// exact or has a stated tolerance): every part must hold its rows of it bit for bit, two frames
// in a row. Each case is a pure function of (seed, case number), printed on failure;
// NUMACOMP_SOAK_CASES=N and NUMACOMP_SOAK_SEED=S run other or more of them.
TEST(Collectives, RandomPartsCombinations) {
  const int P = ranks(), me = rank();
  const std::vector<Strategy> strategies = test::strategies_with_root(P);
  test::soak_cases(12, 0x9a27, [&](test::Rng& rng, std::uint64_t n, std::uint64_t seed) {
    auto pick = [&](int k) { return rng.below(k); };
    const bool large = pick(4) == 0;  // large enough that the threads split the work
    const std::int64_t w = large ? 256 + pick(70) : 1 + pick(40),
                       h = large ? 256 + pick(40) : 1 + pick(30);
    Case c;
    c.image(w, h, pick(2) ? Mode::over : Mode::z, kFormats[pick(3)]);
    c.input = kFormats[pick(3)];
    c.output = kFormats[pick(3)];
    c.output_depth = c.mode == Mode::z && pick(3) != 0;
    c.transport = kTransports[pick(3)];
    c.order = order_variant(pick(3), test::hash_of(seed, 0x0d, n));
    c.strategy = strategies[static_cast<std::size_t>(pick(static_cast<int>(strategies.size())))];
    const std::uint64_t content_seed = rng.next(), contents = rng.next();
    const double active = 0.02 + 0.9 * rng.uniform();
    // Opaque colour (z mode): every rank's image opaque or empty.
    const bool opaque = c.mode == Mode::z && pick(4) == 0;
    c.spec_of = [=](int r) {
      const auto k = (contents >> (3 * (r % 21))) % 5;
      return ImageSpec{opaque ? (k % 2 ? Content::opaque : Content::empty) : test::kAllContents[k],
                       content_seed, active};
    };
    CompositeOptions base = options_of(c);
    base.opaque = opaque;
    const int wire = pick(4);
    if (wire < 3 && static_cast<int>(kFormats[wire]) <= static_cast<int>(c.precision))
      base.wire_color = kFormats[wire];
    const int layout = pick(3);  // rows in order, a random row order, stacked columns
    const int columns = 2 + pick(2);
    if (layout == 1) {
      base.row_order.resize(static_cast<std::size_t>(h));
      std::iota(base.row_order.begin(), base.row_order.end(), 0);
      for (std::int64_t i = h - 1; i > 0; --i)
        std::swap(base.row_order[i], base.row_order[rng.below(static_cast<int>(i) + 1)]);
    } else if (layout == 2) {  // working row v: image row j * columns + t of column t
      for (int t = 0; t < columns; ++t)
        for (std::int64_t y = t; y < h; y += columns) base.row_order.push_back(y);
    }
    CompositeOptions opts = base;
    opts.encoding = pick(2) ? Encoding::sparse : Encoding::dense;
    opts.lend_result = pick(2) == 0;
    // A lent result holds the working precision.
    if (opts.lend_result) c.output = c.precision;
    opts.threads = large ? 1 + pick(3) : 1;
    const bool lend_input = base.row_order.empty() && pick(2) == 0;
    // A renderer draws into a lent framebuffer at the working precision.
    if (lend_input) c.input = c.precision;
    // Parts: random bands (some empty), roots distinct ranks in random order.
    const int nparts = 1 + pick(P);
    const std::vector<int> roots = test::random_order(P, test::hash_of(seed, 0x1207, n));
    for (int i = 0; i < nparts; ++i) {
      std::int64_t left = h;
      for (const auto& q : opts.parts) left -= q.rows;
      const std::int64_t rows =
          i + 1 == nparts ? left : std::min<std::int64_t>(left, rng.below(static_cast<int>(h) + 1));
      opts.parts.push_back({rows, roots[static_cast<std::size_t>(i)]});
    }
    base.encoding = Encoding::dense;
    base.threads = 1;
    std::ostringstream label;
    label << c.label() << (opaque ? " opaque" : "") << " wire "
          << (base.wire_color ? std::string(to_string(*base.wire_color)) : "=") << " layout "
          << layout << " columns " << columns << " parts";
    for (const auto& q : opts.parts) label << " " << q.rows << "@" << q.root;
    label << (opts.encoding == Encoding::sparse ? " sparse" : " dense")
          << (opts.lend_result ? " lent-result" : "") << (lend_input ? " lent-input" : "")
          << " threads " << opts.threads;
    SCOPED_TRACE(label.str());

    auto whole = make_compositor(c, base);
    auto comp = whole ? make_compositor(c, opts) : nullptr;
    if (!whole || !comp) return;  // a failure: the cases stop here
    const Image input = input_of(c, me);
    const ImageDesc od{w, h, c.output, c.output_depth};
    Image all(od);
    whole->composite(input, me == 0 ? all.view() : ImageView());
    if (me == 0) {
      const ColorFormat at = base.wire_color.value_or(c.precision);
      if (c.mode == Mode::z || !base.wire_color) {
        std::vector<Image> in;
        for (int r = 0; r < P; ++r) in.push_back(input_of(c, r));
        const ReferenceImage ref = reference_composite(test::views(in), c.mode, c.order, at);
        EXPECT_TRUE(test::matches_reference(all.view(), ref, {0, w * h}, c.mode, at, P));
      }
    }
    broadcast_result(all);

    const MyPart mine = my_part(opts, me);
    const std::int64_t my_rows = mine.rows;
    Image own(ImageDesc{w, my_rows, c.output, c.output_depth}), decoy(od);
    test::fill_bytes(decoy.view(), kSentinel);
    for (int frame = 0; frame < 2; ++frame) {
      test::fill_bytes(own.view(), static_cast<std::uint8_t>(kSentinel + frame));
      ImageView out = mine.index < 0 ? decoy.view() : own.view();
      if (mine.index >= 0 && opts.lend_result) {
        out = comp->result_buffer();
        test::fill_bytes(out, static_cast<std::uint8_t>(kSentinel + frame));
        if (!c.output_depth)
          out = ImageView(ImageDesc{w, my_rows, c.precision, false}, out.color(), nullptr);
      }
      if (lend_input) {
        const ImageView fb = comp->framebuffer();
        convert(input, fb);
        comp->composite(fb, out);
      } else {
        comp->composite(input, out);
      }
      check_part(out, decoy, all, mine, base.row_order, c.output_depth, frame);
    }
  });
}

// Bad parts and row orders: the same error on every rank.
// Where the result holds the working bytes as they are, each rank's last blend writes its pixels
// straight into the gathered output (on the root) or the root's lent result (ranks that map the
// root); elsewhere, and without gather, the pixels are decoded from the working image afterwards.
// Both give the same bytes: every rank's distributed result (gather off), sent to the root, must
// equal the root's gathered output there bit for bit, over both modes, every precision, dense and
// sparse pieces, interleaved rows and a lent result, every strategy (last rounds of two members,
// written directly, and of more, decoded), and two frames in a row.
TEST(Collectives, GatheredResultEqualsTheDistributedOne) {
  const int P = ranks(), me = rank();
  const std::vector<Strategy> strategies = test::strategies_with_root(P);
  int n = 0;
  for (const char* transport : {"shm", "mpi"})
    for (Mode mode : kModes)
      for (ColorFormat prec : kFormats)
        for (Encoding enc : {Encoding::dense, Encoding::sparse})
          for (int variant = 0; variant < 3; ++variant, ++n) {  // plain, interleaved, lent
            Case c;
            c.image(37, 23, mode, prec);
            c.output_depth = mode == Mode::z && n % 2 == 0;
            c.transport = transport;
            c.root = n % P;
            c.order = order_variant(n, 900 + n);
            c.strategy = strategies[static_cast<std::size_t>(n) % strategies.size()];
            c.spec_of = [n](int r) {
              // Few active pixels in half the cases, so that sparse pieces pay and pixels empty
              // on every rank stay stale through the rounds.
              return ImageSpec{test::kAllContents[(r + n) % 5], static_cast<std::uint64_t>(40 + n),
                               n % 2 ? 0.3 : 0.02};
            };
            CompositeOptions o = options_of(c);
            o.encoding = enc;
            o.interleave = variant == 1;
            o.lend_result = variant == 2;
            CompositeOptions d = o;
            d.gather = false;
            d.lend_result = false;
            SCOPED_TRACE(c.label() + (enc == Encoding::sparse ? " sparse" : " dense") +
                         (variant == 1   ? " interleaved"
                          : variant == 2 ? " lent"
                                         : ""));
            auto gathered = make_compositor(c, o);
            // Auto may give a small gathered frame to the root (root_plan_pays); the distributed
            // result then takes the same plan.
            if (gathered && c.strategy.kind == Strategy::Kind::automatic &&
                gathered->plan().onto_root())
              d.strategy = Strategy{Strategy::Kind::root, {}};
            auto distributed = make_compositor(c, d);
            if (!gathered || !distributed) continue;
            const Image input = input_of(c, me);
            const ImageDesc od{c.width, c.height, c.output, c.output_depth};
            Image out(od), part(od);
            for (int frame = 0; frame < 2; ++frame) {
              ImageView g = me == c.root ? out.view() : ImageView();
              if (me == c.root && o.lend_result) {
                g = gathered->result_buffer();
                if (!c.output_depth) g = ImageView(od, g.color(), nullptr);
              }
              // Pixels left unwritten show: no output starts out looking like a result.
              if (me == c.root) test::fill_bytes(g, static_cast<std::uint8_t>(kSentinel + frame));
              test::fill_bytes(part.view(), static_cast<std::uint8_t>(kSentinel + 2 + frame));
              gathered->composite(input, g);
              distributed->composite(input, part.view());
              // Every rank's owned pixels to the root, range by range, colour then depth.
              const std::size_t bpp = bytes_per_pixel(c.output);
              std::int64_t wrong = 0;
              for (int r = 0; r < P; ++r) {
                std::int64_t count = 0;
                std::vector<Range> mine;
                if (me == r) {
                  mine = distributed->owned_pixels();
                  count = static_cast<std::int64_t>(mine.size());
                }
                if (r != c.root && (me == r || me == c.root)) {
                  if (me == r)
                    MPI_Send(&count, 1, MPI_INT64_T, c.root, 0, world());
                  else
                    MPI_Recv(&count, 1, MPI_INT64_T, r, 0, world(), MPI_STATUS_IGNORE);
                }
                if (me != r && me != c.root) continue;
                mine.resize(static_cast<std::size_t>(count));
                if (r != c.root) {
                  const int words = static_cast<int>(2 * count);
                  if (me == r)
                    MPI_Send(mine.data(), words, MPI_INT64_T, c.root, 1, world());
                  else
                    MPI_Recv(mine.data(), words, MPI_INT64_T, r, 1, world(), MPI_STATUS_IGNORE);
                }
                for (const Range x : mine) {
                  const auto at = static_cast<std::size_t>(x.begin),
                             m = static_cast<std::size_t>(x.size());
                  std::vector<std::byte> cb(m * bpp);
                  std::vector<float> zb(c.output_depth ? m : 0);
                  if (me == r) {
                    std::memcpy(cb.data(), part.view().color() + at * bpp, m * bpp);
                    if (c.output_depth)
                      std::memcpy(zb.data(), part.view().depth() + at, m * sizeof(float));
                  }
                  if (r != c.root) {
                    if (me == r) {
                      MPI_Send(cb.data(), static_cast<int>(cb.size()), MPI_BYTE, c.root, 2,
                               world());
                      if (c.output_depth)
                        MPI_Send(zb.data(), static_cast<int>(m), MPI_FLOAT, c.root, 3, world());
                    } else {
                      MPI_Recv(cb.data(), static_cast<int>(cb.size()), MPI_BYTE, r, 2, world(),
                               MPI_STATUS_IGNORE);
                      if (c.output_depth)
                        MPI_Recv(zb.data(), static_cast<int>(m), MPI_FLOAT, r, 3, world(),
                                 MPI_STATUS_IGNORE);
                    }
                  }
                  if (me != c.root) continue;
                  wrong += std::memcmp(cb.data(), g.color() + at * bpp, m * bpp) != 0;
                  if (c.output_depth)
                    wrong += std::memcmp(zb.data(), g.depth() + at, m * sizeof(float)) != 0;
                }
              }
              EXPECT_EQ(wrong, 0) << "ranges of the gathered output differ from the distributed "
                                     "result (frame "
                                  << frame << ")";
            }
          }
}

TEST(Collectives, PartsAndRowOrdersAreChecked) {
  const int P = ranks();
  auto error_of = [&](const CompositeOptions& o) -> std::string {
    try {
      Compositor comp(world(), 8, 6, o);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  auto expect_error = [&](const CompositeOptions& o, const std::string& part) {
    const std::string e = error_of(o);
    EXPECT_NE(e.find(part), std::string::npos) << "got '" << e << "'";
  };
  CompositeOptions o;
  o.parts = {{5, 0}};
  expect_error(o, "5 rows in all");
  o.parts = {{3, 0}, {3, 0}};
  expect_error(o, "root of two result parts");
  o.parts = {{6, P}};
  expect_error(o, "is not a rank");
  o.parts = {{6, 0}};
  o.gather = false;
  expect_error(o, "need gather");
  o.gather = true;
  o.interleave = true;
  expect_error(o, "interleave");
  o = CompositeOptions{};
  o.row_order = {0, 1, 2, 3, 4, 4};
  expect_error(o, "not a permutation");
  o.row_order = {0, 1, 2};
  expect_error(o, "has 3 rows");
  o.row_order = {5, 4, 3, 2, 1, 0};
  EXPECT_EQ(error_of(o), "");
}

}  // namespace
}  // namespace numacomp
