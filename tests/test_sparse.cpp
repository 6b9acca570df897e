// Sparse compositing under mpirun (registered at P = 1, 2, 3, 4, 5, 8): the collective checks of
// test_collectives.cpp repeated with sparse images, valid regions (empty, single-pixel, touching
// the border, disjoint between ranks), wire formats, opaque colour, quantised depth, depth mode
// and row interleaving, over the mpi and shm transports.
//
// The oracle is dense compositing: a second compositor with the same options but
// Encoding::dense and no regions, fed the inputs with every pixel outside the region emptied,
// must give the same bits (z and over mode alike: skipping empty pixels is exact, see
// collectives/sparse.hpp). The sparse compositor gets inputs whose pixels outside the region are
// garbage that would win every depth test and change every blend if it were read. z mode is also
// checked against the serial reference. Traffic: sparse bytes never exceed dense bytes plus the
// 32-byte header of each piece sent.
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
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

using test::rank;
using test::ranks;
using test::world;

enum class Region { full, empty_all, empty_some, single_pixel, border, disjoint, random, cluster };
constexpr Region kRegions[] = {Region::full,         Region::empty_all, Region::empty_some,
                               Region::single_pixel, Region::border,    Region::disjoint,
                               Region::random,       Region::cluster};
const char* name(Region k) {
  const char* names[] = {"full",   "empty-all", "empty-some", "single-pixel",
                         "border", "disjoint",  "random",     "cluster"};
  return names[static_cast<int>(k)];
}

// Rank r's valid rectangle of a w x h image.
Rect region_of(Region k, int r, std::int64_t w, std::int64_t h, std::uint64_t seed) {
  const int p = ranks();
  test::Rng rng(test::hash_of(seed, 31, static_cast<std::uint64_t>(r)));
  auto random_rect = [&] {
    const std::int64_t x = rng.below(static_cast<int>(w)), y = rng.below(static_cast<int>(h));
    return Rect{x, y, 1 + rng.below(static_cast<int>(w - x)),
                1 + rng.below(static_cast<int>(h - y))};
  };
  switch (k) {
    case Region::full:
      return Rect::full(w, h);
    case Region::empty_all:
      return Rect{w / 2, h / 2, 0, h - h / 2};
    case Region::empty_some:
      return r % 2 == 0 ? Rect{0, 0, 0, 0} : random_rect();
    case Region::single_pixel:
      return Rect{(r * 7) % w, (r * 3) % h, 1, 1};
    case Region::border:
      switch (r % 5) {
        case 0:
          return Rect{0, 0, std::max<std::int64_t>(1, w / 3), h};  // left edge
        case 1:
          return Rect{w - std::max<std::int64_t>(1, w / 3), 0, std::max<std::int64_t>(1, w / 3),
                      h};  // right edge
        case 2:
          return Rect{0, 0, w, std::max<std::int64_t>(1, h / 3)};  // top edge
        case 3:
          return Rect{0, h - 1, w, 1};  // bottom row
        default:
          return Rect{w - 1, h - 1, 1, 1};  // bottom-right corner pixel
      }
    case Region::disjoint: {  // horizontal strips, one per rank (some empty when h < P)
      const std::int64_t y0 = r * h / p, y1 = (r + 1) * h / p;
      return Rect{0, y0, w, y1 - y0};
    }
    case Region::random:
      return random_rect();
    case Region::cluster:  // every rank in the same corner: active pixels cluster
      return Rect{0, 0, std::max<std::int64_t>(1, w / 4), std::max<std::int64_t>(1, h / 4)};
  }
  return {};
}

struct Case : test::CaseBase {
  std::optional<ColorFormat> wire_color;
  bool opaque = false;
  DepthWire wire_depth = DepthWire::f32;
  double near = 0, far = 0;
  bool interleave = false;
  bool windowed = false;  // the sparse compositor gets region-sized input buffers
  Region region = Region::full;
  std::uint64_t seed = 1;
  std::function<ImageSpec(int)> spec_of = [](int) { return ImageSpec{Content::sparse, 1, 0.3}; };
  // Replaces the generated depth of rank r's pixel i (quantised-depth tests).
  std::function<float(int, std::int64_t, float)> depth_of;
  bool reference = true;  // z mode: also compare with the serial reference
  int threads = 0;        // CompositeOptions::threads (0: the default)

  std::string label() const {
    std::ostringstream s;
    s << base_label() << " wire " << (wire_color ? to_string(*wire_color) : "=")
      << (opaque ? " opaque" : "") << " depth " << to_string(wire_depth)
      << (interleave ? " interleave" : "") << (windowed ? " windowed" : "")
      << (threads ? " threads " + std::to_string(threads) : "") << " region " << name(region)
      << " seed " << seed << " inputs:";
    for (int r = 0; r < ranks(); ++r) s << " " << spec_of(r).to_string();
    return s.str();
  }
  Rect rect(int r) const { return region_of(region, r, width, height, seed); }
};

CompositeOptions options_of(const Case& c, Encoding e) {
  CompositeOptions o = c.base_options();
  o.encoding = e;
  o.wire_color = c.wire_color;
  o.opaque = c.opaque;
  o.wire_depth = c.wire_depth;
  o.depth_near = c.near;
  o.depth_far = c.far;
  o.interleave = c.interleave;
  o.threads = c.threads;
  return o;
}

bool in_rect(const Rect& r, std::int64_t w, std::int64_t i) {
  const std::int64_t x = i % w, y = i / w;
  return x >= r.x && x < r.x + r.w && y >= r.y && y < r.y + r.h;
}

void set_empty(Image& img, std::int64_t i) {
  std::memset(img.view().color() + i * bytes_per_pixel(img.desc().color), 0,
              bytes_per_pixel(img.desc().color));
  if (img.desc().depth) img.set_depth(i, kEmptyDepth);
}

// Every rank's input as the dense oracle sees it: pixels outside the region empty.
std::vector<Image> masked_inputs(const Case& c) {
  const ImageDesc d{c.width, c.height, c.input, true};
  std::vector<Image> in = test::make_images(d, ranks(), c.spec_of);
  for (int r = 0; r < ranks(); ++r) {
    const Rect rr = c.rect(r);
    for (std::int64_t i = 0; i < d.pixels(); ++i) {
      if (c.depth_of && in[r].depth(i) < kEmptyDepth && !std::isnan(in[r].depth(i)))
        in[r].set_depth(i, c.depth_of(r, i, in[r].depth(i)));
      if (!in_rect(rr, c.width, i)) set_empty(in[r], i);
    }
  }
  return in;
}

// This rank's input for the sparse compositor: the region's pixels, with garbage outside it that
// would win every depth test and show in every blend if it were read.
Image sparse_input(const Case& c, const Image& masked) {
  const Rect rr = c.rect(rank());
  if (c.windowed) {
    Image win(ImageDesc{rr.w, rr.h, c.input, true});
    for (std::int64_t y = 0; y < rr.h; ++y)
      convert(ConstImageView(
                  ImageDesc{rr.w, 1, c.input, true},
                  masked.view().color() + ((rr.y + y) * c.width + rr.x) * bytes_per_pixel(c.input),
                  masked.view().depth() + (rr.y + y) * c.width + rr.x),
              ImageView(ImageDesc{rr.w, 1, c.input, true},
                        win.view().color() + y * rr.w * bytes_per_pixel(c.input),
                        win.view().depth() + y * rr.w));
    return win;
  }
  Image g = masked;
  for (std::int64_t i = 0; i < c.width * c.height; ++i)
    if (!in_rect(rr, c.width, i)) {
      g.set(i, {0.75f, 0.5f, 0.25f, 1.0f});
      g.set_depth(i, -1.0f);
    }
  return g;
}

// Active pixels of a masked input as the engine counts them: after rounding to the wire format.
std::uint64_t active_of(const Case& c, const Image& img) {
  Image q(ImageDesc{c.width, c.height, c.wire_color.value_or(c.precision), true});
  convert(img, q.view());
  std::uint64_t n = 0;
  for (std::int64_t i = 0; i < c.width * c.height; ++i) {
    if (c.mode == Mode::over) {
      const Rgba32f p = q.get(i);
      n += p.r != 0 || p.g != 0 || p.b != 0 || p.a != 0;
    } else {
      n += q.depth(i) < kEmptyDepth;  // NaN compares false
    }
  }
  return n;
}

// Piece transfers this rank makes in one frame (each costs at most one 32-byte header extra).
std::uint64_t transfers(const Plan& p, int r, bool gather, int root) {
  const RankPlan& rp = p.rank[static_cast<std::size_t>(r)];
  std::uint64_t t = rp.fold == RankPlan::Fold::send ? 1 : 0;
  for (const Round& rd : rp.rounds)
    for (std::size_t m = 0; m < rd.pieces.size(); ++m)
      t += static_cast<int>(m) != rd.position && !rd.pieces[m].empty();
  if (gather && r != root && !rp.result.empty()) ++t;
  return t;
}

constexpr std::uint8_t kSentinel = 0xa5;

struct Outcome {
  FrameStats sparse, dense;
  bool ok = false;
};

// Composites one frame with both compositors and compares.
Outcome run_frame(const Case& c, Compositor& sparse, Compositor& dense) {
  Outcome res;
  const int me = rank();
  const std::vector<Image> masked = masked_inputs(c);
  const Image in = sparse_input(c, masked[me]);
  const Image in_copy = in;
  const bool has_output = !c.gather || me == c.root;
  const ImageDesc od{c.width, c.height, c.output, c.output_depth};
  Image out_s, out_d;
  if (has_output) {
    out_s = Image(od);
    out_d = Image(od);
    test::fill_bytes(out_s.view(), kSentinel);
    test::fill_bytes(out_d.view(), kSentinel);
  }
  try {
    res.sparse = sparse.composite(in, has_output ? out_s.view() : ImageView(), c.rect(me));
    res.dense = dense.composite(masked[me], has_output ? out_d.view() : ImageView());
  } catch (const std::exception& e) {
    ADD_FAILURE() << "composite threw: " << e.what();
    return res;
  }
  EXPECT_TRUE(test::same_bytes(in, in_copy, {0, in.desc().pixels()})) << "input modified";
  EXPECT_EQ(res.sparse.active_pixels, active_of(c, masked[me]));
  EXPECT_EQ(res.dense.active_pixels, active_of(c, masked[me]));
  bool same = true;
  if (has_output) {
    const std::vector<Range> mine =
        c.gather ? std::vector<Range>{{0, c.width * c.height}} : sparse.owned_pixels();
    EXPECT_EQ(mine, c.gather ? mine : dense.owned_pixels());
    for (const Range& r : mine) same = same && test::same_bytes(out_s, out_d, r);
    EXPECT_TRUE(same) << "sparse and dense compositing differ";
    if (!c.gather) {
      std::int64_t at = 0;
      for (const Range& r : mine) {
        EXPECT_TRUE(test::all_bytes(out_s, {at, r.begin}, kSentinel)) << "written outside owned";
        at = r.end;
      }
      EXPECT_TRUE(test::all_bytes(out_s, {at, c.width * c.height}, kSentinel))
          << "written outside owned";
    }
    if (c.mode == Mode::z && c.reference && c.wire_depth == DepthWire::f32) {
      const ReferenceImage ref = reference_composite(test::views(masked), c.mode, c.order,
                                                     c.wire_color.value_or(c.precision));
      for (const Range& r : mine)
        EXPECT_TRUE(test::matches_reference(out_s, ref, r, c.mode,
                                            c.wire_color.value_or(c.precision), ranks()));
    }
  }
  // Traffic: sparse never exceeds dense plus one header per piece sent.
  const FrameStats ts = reduce_stats(world(), res.sparse), td = reduce_stats(world(), res.dense);
  const std::uint64_t t = transfers(sparse.plan(), me, c.gather, c.root);
  std::uint64_t all_t = t;
  MPI_Allreduce(MPI_IN_PLACE, &all_t, 1, MPI_UINT64_T, MPI_SUM, world());
  EXPECT_LE(ts.bytes_sent, td.bytes_sent + sizeof(PieceHeader) * all_t);
  if (c.transport == "mpi") {
    EXPECT_LE(res.sparse.bytes_sent, res.dense.bytes_sent + sizeof(PieceHeader) * t);
  }
  EXPECT_LE(ts.pixels_sent, td.pixels_sent);
  EXPECT_EQ(ts.max_blended_pixels, [&] {
    std::uint64_t m = res.sparse.blended_pixels;
    MPI_Allreduce(MPI_IN_PLACE, &m, 1, MPI_UINT64_T, MPI_MAX, world());
    return m;
  }());
  res.ok = test::all_ranks(world(), same);
  return res;
}

// The case's Compositor with `encoding` (collective); null, with a failure, when it throws. The
// ranks agree on the error, so all of them get null.
std::unique_ptr<Compositor> make_compositor(const Case& c, Encoding encoding) {
  try {
    return std::make_unique<Compositor>(world(), c.width, c.height, options_of(c, encoding));
  } catch (const std::exception& e) {
    ADD_FAILURE() << "Compositor threw: " << e.what();
    return nullptr;
  }
}

// The case's sparse and dense Compositors (collective); false, with a failure, when one throws.
bool make_compositors(const Case& c, std::unique_ptr<Compositor>& sparse,
                      std::unique_ptr<Compositor>& dense) {
  sparse = make_compositor(c, Encoding::sparse);
  if (sparse) dense = make_compositor(c, Encoding::dense);
  return sparse && dense;
}

Outcome run_case(const Case& c) {
  SCOPED_TRACE(c.label());
  std::unique_ptr<Compositor> sparse, dense;
  if (!make_compositors(c, sparse, dense)) return {};
  return run_frame(c, *sparse, *dense);
}

// Composites c's inputs with `comp`, which must fail: every rank throws the same Error, and its
// message mentions `topic`.
void expect_agreed_error(Compositor& comp, const Case& c, const std::string& topic) {
  const std::vector<Image> in = masked_inputs(c);
  Image out(ImageDesc{c.width, c.height, ColorFormat::rgba32f, true});
  std::string msg;
  try {
    comp.composite(in[rank()], rank() == 0 ? out.view() : ImageView());
  } catch (const Error& e) {
    msg = e.what();
  }
  const std::vector<std::string> all = test::allgather_strings(world(), msg);
  for (const std::string& m : all) {
    EXPECT_EQ(m, all[0]);
    EXPECT_NE(m.find(topic), std::string::npos) << m;
  }
}

std::vector<int> order_variant(int variant, std::uint64_t seed) {
  switch (variant % 3) {
    case 0:
      return {};
    case 1:
      return test::random_order(ranks(), seed);
    default: {
      std::vector<int> o = identity_order(ranks());
      std::reverse(o.begin(), o.end());
      return o;
    }
  }
}

const char* const kTransports[] = {"mpi", "shm"};

std::uint64_t hash_of_case(std::uint64_t seed, std::uint64_t n) {
  return test::hash_of(seed, 0x5eed, n);
}

// The core collective checks with sparse images: every strategy x mode x precision, the other
// dimensions rotating with the case number.
TEST(Sparse, EveryStrategyModeAndPrecision) {
  const std::pair<int, int> sizes[] = {{1, 1}, {7, 3}, {37, 23}};
  int n = 0;
  for (const Strategy& s : test::strategies_with_root(ranks()))
    for (Mode mode : {Mode::z, Mode::over})
      for (ColorFormat prec : kFormats) {
        Case c;
        std::tie(c.width, c.height) = sizes[n % 3];
        c.mode = mode;
        c.precision = prec;
        c.output = n % 4 == 0 ? ColorFormat::rgba32f : prec;
        c.output_depth = mode == Mode::z && n % 5 != 0;
        c.input = kFormats[(n / 3) % 3];
        c.strategy = s;
        c.order = order_variant(n, 7100 + n);
        c.root = (n / 2) % 2 ? ranks() - 1 : 0;
        c.gather = (n / 4) % 2 == 0;
        c.transport = kTransports[(n / 3) % 2];
        c.region = kRegions[n % 8];
        c.interleave = n % 7 == 3;
        c.windowed = n % 5 == 2;
        c.seed = 200 + static_cast<std::uint64_t>(n);
        const int base = n;
        c.spec_of = [base](int r) {
          return ImageSpec{test::kAllContents[(r + base) % 5],
                           static_cast<std::uint64_t>(300 + base), 0.3};
        };
        run_case(c);
        ++n;
      }
}

// Every kind of valid region with both modes and transports, full-size and region-sized inputs.
TEST(Sparse, ValidRegions) {
  int n = 0;
  for (Region k : kRegions)
    for (Mode mode : {Mode::z, Mode::over})
      for (const char* transport : kTransports) {
        Case c;
        c.image(29, 17, mode, n % 2 ? ColorFormat::rgba8 : ColorFormat::rgba32f);
        c.output_depth = mode == Mode::z;
        c.strategy = n % 3 == 0 ? Strategy{Strategy::Kind::bswap, {}}
                                : (n % 3 == 1 ? Strategy{Strategy::Kind::direct, {}} : Strategy{});
        c.order = order_variant(n, 40 + n);
        c.gather = n % 4 != 3;
        c.root = n % 2 ? ranks() - 1 : 0;
        c.transport = transport;
        c.region = k;
        c.windowed = n % 2 == 1;
        c.seed = 60 + static_cast<std::uint64_t>(n);
        c.spec_of = [n](int r) {
          return ImageSpec{r % 3 == 2 ? Content::ties : Content::translucent,
                           static_cast<std::uint64_t>(80 + n)};
        };
        run_case(c);
        ++n;
      }
}

// Sparse pieces in the working format over shm are read in place: the sender writes only the run
// words and the reader blends each run from the sender's uncompacted planes (with two pretend
// hosts, next to compacted pieces sent as messages in the same rounds). Every strategy and mode,
// uneven regions, orders, roots, gather with and without depth, distributed results, interleaving
// and several frames on one compositor pair (stale pixels of the earlier frame lie in the planes).
TEST(Sparse, InPlaceRunsOverSharedMemory) {
  const Region regions[] = {Region::random, Region::cluster, Region::disjoint, Region::border,
                            Region::empty_some};
  int n = 0;
  for (const Strategy& s : test::strategies_for(ranks()))
    for (Mode mode : {Mode::z, Mode::over, Mode::depth}) {
      Case c;
      c.width = 37;
      c.height = 23;
      c.mode = mode;
      c.precision = mode == Mode::depth ? ColorFormat::rgba32f : kFormats[n % 3];
      if (n % 2) c.wire_color = c.precision;  // stated, but the same: still no narrowing
      c.input = kFormats[(n + 1) % 3];
      c.output = n % 3 == 0 ? ColorFormat::rgba32f : c.precision;
      c.output_depth = mode == Mode::depth || (mode == Mode::z && n % 4 != 1);
      c.strategy = s;
      c.order = order_variant(n, 8100 + n);
      c.root = (n / 2) % 2 ? ranks() - 1 : 0;
      c.gather = n % 5 != 4;
      c.transport = "shm";
      c.interleave = n % 4 == 3;
      SCOPED_TRACE(c.label());
      std::unique_ptr<Compositor> sparse, dense;
      if (!make_compositors(c, sparse, dense)) continue;
      for (int f = 0; f < 3; ++f) {
        SCOPED_TRACE("frame " + std::to_string(f));
        c.region = f == 1 ? Region::full : regions[(n + f) % 5];
        c.windowed = (n + f) % 3 == 2 && c.region != Region::full;
        c.seed = 8300 + static_cast<std::uint64_t>(3 * n + f);
        c.spec_of = [n, f](int r) {
          return ImageSpec{test::kAllContents[(r + n + f) % 5],
                           static_cast<std::uint64_t>(8400 + 3 * n + f), 0.25};
        };
        EXPECT_TRUE(run_frame(c, *sparse, *dense).ok);
      }
      ++n;
    }
}

// Narrower colour on the wire, opaque RGB: sparse equals dense, and z mode equals the reference
// at the wire precision (each rank's own input is rounded to it too).
TEST(Sparse, WireColourFormats) {
  struct W {
    Mode mode;
    ColorFormat precision, wire;
    bool opaque;
  };
  const W cases[] = {{Mode::z, ColorFormat::rgba32f, ColorFormat::rgba16f, false},
                     {Mode::z, ColorFormat::rgba32f, ColorFormat::rgba8, false},
                     {Mode::z, ColorFormat::rgba16f, ColorFormat::rgba8, true},
                     {Mode::z, ColorFormat::rgba32f, ColorFormat::rgba32f, true},
                     {Mode::z, ColorFormat::rgba8, ColorFormat::rgba8, true},
                     {Mode::over, ColorFormat::rgba32f, ColorFormat::rgba16f, false},
                     {Mode::over, ColorFormat::rgba32f, ColorFormat::rgba8, false},
                     {Mode::over, ColorFormat::rgba16f, ColorFormat::rgba8, false}};
  int n = 0;
  for (const W& w : cases)
    for (bool gather : {true, false}) {
      Case c;
      c.width = 23;
      c.height = 11;
      c.mode = w.mode;
      c.precision = w.precision;
      c.wire_color = w.wire;
      c.opaque = w.opaque;
      c.output = n % 3 == 0 ? ColorFormat::rgba32f : w.precision;
      c.output_depth = w.mode == Mode::z && n % 4 != 1;
      c.order = order_variant(n, 500 + n);
      c.gather = gather;
      c.root = n % 2 ? ranks() - 1 : 0;
      c.transport = kTransports[n % 2];
      c.region = kRegions[(n + 3) % 8];
      c.interleave = n % 3 == 1;
      c.seed = 90 + static_cast<std::uint64_t>(n);
      c.spec_of = [&w, n](int r) {
        return ImageSpec{w.opaque ? (r % 2 ? Content::opaque : Content::empty)
                                  : (r % 2 ? Content::sparse : Content::translucent),
                         static_cast<std::uint64_t>(110 + n), 0.4};
      };
      run_case(c);
      ++n;
    }
}

// A rank whose input breaks the opaque promise: every rank throws the same error, and the
// compositor keeps working.
TEST(Sparse, OpaqueIsChecked) {
  Case c;
  c.opaque = true;
  c.spec_of = [](int r) {
    return ImageSpec{r == ranks() - 1 ? Content::translucent : Content::opaque, 5};
  };
  Compositor comp(world(), c.width, c.height, options_of(c, Encoding::sparse));
  expect_agreed_error(comp, c, "opaque");
  // Options that cannot hold are rejected up front.
  CompositeOptions bad = options_of(c, Encoding::sparse);
  bad.mode = Mode::over;
  EXPECT_THROW(Compositor(world(), 4, 4, bad), Error);
  Case ok = c;
  ok.spec_of = [](int) { return ImageSpec{Content::opaque, 6}; };
  const std::unique_ptr<Compositor> dense = make_compositor(ok, Encoding::dense);
  ASSERT_TRUE(dense);
  EXPECT_TRUE(run_frame(ok, comp, *dense).ok);
}

// Quantised depth keeps the winners when fragments are equal or at least a step apart: the
// colours equal float-depth compositing bit for bit, and the depth is the quantised one.
TEST(Sparse, QuantisedDepthKeepsWinners) {
  int n = 0;
  for (DepthWire dw : {DepthWire::u16, DepthWire::u24})
    for (const char* transport : kTransports)
      for (bool gather : {true, false}) {
        Case c;
        c.width = 31;
        c.height = 9;
        c.wire_depth = dw;
        c.near = 0.0;  // floats are dense near 0, so the grid below survives rounding to float
        c.far = 6.0;
        c.gather = gather;
        c.transport = transport;
        c.root = n % 2 ? ranks() - 1 : 0;
        c.order = order_variant(n, 800 + n);
        c.region = kRegions[(n * 3) % 8];
        c.interleave = n % 2 == 1;
        c.seed = 700 + static_cast<std::uint64_t>(n);
        const DepthCodec codec{dw, c.near, c.far};
        // Depths on a grid 1.5 steps apart, few enough values that ranks often tie exactly.
        c.depth_of = [codec](int r, std::int64_t i, float) {
          const std::uint64_t j =
              test::hash_of(17, static_cast<std::uint64_t>(r), static_cast<std::uint64_t>(i)) % 40;
          return static_cast<float>(codec.near +
                                    (static_cast<double>(j) * 1.5 + 0.25) * codec.step());
        };
        c.spec_of = [n](int r) {
          return ImageSpec{r % 2 ? Content::sparse : Content::translucent,
                           static_cast<std::uint64_t>(900 + n), 0.5};
        };
        SCOPED_TRACE(c.label());
        // Sparse quantised against dense quantised.
        EXPECT_TRUE(run_case(c).ok);
        // Quantised against float depth: same colours, depth = decode(encode(float depth)).
        Case f = c;
        f.wire_depth = DepthWire::f32;
        const std::unique_ptr<Compositor> q = make_compositor(c, Encoding::sparse);
        const std::unique_ptr<Compositor> fl = q ? make_compositor(f, Encoding::dense) : nullptr;
        if (!fl) continue;
        const std::vector<Image> in = masked_inputs(c);
        const bool has_output = !gather || rank() == c.root;
        Image oq(ImageDesc{c.width, c.height, ColorFormat::rgba32f, true}), of = oq;
        q->composite(in[rank()], has_output ? oq.view() : ImageView());
        fl->composite(in[rank()], has_output ? of.view() : ImageView());
        ++n;
        if (!has_output) continue;
        const std::vector<Range> mine =
            gather ? std::vector<Range>{{0, c.width * c.height}} : q->owned_pixels();
        std::int64_t bad_colour = 0, bad_depth = 0;
        for (const Range& r : mine)
          for (std::int64_t i = r.begin; i < r.end; ++i) {
            const Rgba32f a = oq.get(i), b = of.get(i);
            bad_colour += std::memcmp(&a, &b, sizeof a) != 0;
            const float want = codec.decode(codec.encode(of.depth(i)));
            bad_depth += std::memcmp(&want, &oq.view().depth()[i], 4) != 0;
          }
        EXPECT_EQ(bad_colour, 0) << "quantised depth changed a winner";
        EXPECT_EQ(bad_depth, 0) << "depth is not the quantised float depth";
      }
}

// A depth outside the stated range is an error on every rank; the compositor keeps working.
TEST(Sparse, QuantisedDepthOutsideTheRangeIsAnError) {
  Case c;
  c.wire_depth = DepthWire::u16;
  c.near = 0.0;
  c.far = 0.5;  // generated depths lie in [0, 1]
  Compositor comp(world(), c.width, c.height, options_of(c, Encoding::sparse));
  expect_agreed_error(comp, c, "depth range");
  CompositeOptions bad = options_of(c, Encoding::sparse);
  bad.depth_far = bad.depth_near;
  EXPECT_THROW(Compositor(world(), 4, 4, bad), Error);
  Case ok = c;
  ok.far = 1.0;
  std::unique_ptr<Compositor> s2, d2;
  ASSERT_TRUE(make_compositors(ok, s2, d2));
  EXPECT_TRUE(run_frame(ok, *s2, *d2).ok);
}

// Depth mode: only depth travels; the result is the nearest depth (ties to the front), colour 0.
TEST(Sparse, DepthMode) {
  int n = 0;
  for (const char* transport : kTransports)
    for (bool gather : {true, false})
      for (DepthWire dw : {DepthWire::f32, DepthWire::u24}) {
        Case c;
        c.width = 19;
        c.height = 13;
        c.mode = Mode::depth;
        c.gather = gather;
        c.transport = transport;
        c.wire_depth = dw;
        c.near = -1.0;
        c.far = 1.0;
        c.order = order_variant(n, 1300 + n);
        c.root = n % 2 ? ranks() - 1 : 0;
        c.region = kRegions[(n * 5 + 1) % 8];
        c.interleave = n % 3 == 0;
        c.seed = 1200 + static_cast<std::uint64_t>(n);
        c.spec_of = [n](int r) {
          return ImageSpec{r % 2 ? Content::ties : Content::sparse,
                           static_cast<std::uint64_t>(1400 + n), 0.3};
        };
        SCOPED_TRACE(c.label());
        EXPECT_TRUE(run_case(c).ok);
        // Against the nearest depth computed here.
        const std::unique_ptr<Compositor> comp = make_compositor(c, Encoding::sparse);
        if (!comp) continue;
        const std::vector<Image> in = masked_inputs(c);
        const bool has_output = !gather || rank() == c.root;
        Image out(ImageDesc{c.width, c.height, ColorFormat::rgba16f, true});
        test::fill_bytes(out.view(), kSentinel);
        comp->composite(in[rank()], has_output ? out.view() : ImageView(), c.rect(rank()));
        ++n;
        if (!has_output) continue;
        const std::vector<int> order = c.order.empty() ? identity_order(ranks()) : c.order;
        const DepthCodec codec{dw, c.near, c.far};
        std::int64_t bad = 0;
        for (const Range& r :
             gather ? std::vector<Range>{{0, c.width * c.height}} : comp->owned_pixels())
          for (std::int64_t i = r.begin; i < r.end; ++i) {
            float best = kEmptyDepth;
            for (int q : order) {  // front to back: only a strictly nearer depth replaces
              float z = in[q].depth(i);
              if (std::isnan(z)) z = kEmptyDepth;
              z = codec.encode(z);
              if (z < best) best = z;
            }
            const float want = codec.decode(best);
            const Rgba32f col = out.get(i);
            bad += std::memcmp(&want, &out.view().depth()[i], 4) != 0 || col.a != 0 || col.r != 0;
          }
        EXPECT_EQ(bad, 0);
      }
}

// Clustered active pixels: interleaving rows evens out the pixels each rank blends, and changes
// nothing in z mode. (The measured effect is in docs/SPARSE.md.)
// Depth mode writes no colour, so an output may come without a colour buffer (a depth-only pass):
// the depth plane alone is written, equal to the reference's nearest depths, gathered and
// distributed, dense and sparse.
TEST(Sparse, DepthModeOutputWithoutColour) {
  const std::int64_t w = 23, h = 17, N = w * h;
  const ImageDesc d{w, h, ColorFormat::rgba32f, true};
  for (bool gather : {true, false})
    for (Encoding e : {Encoding::dense, Encoding::sparse}) {
      SCOPED_TRACE(std::string(gather ? "gather " : "distributed ") + std::string(to_string(e)));
      CompositeOptions o;
      o.mode = Mode::depth;
      o.gather = gather;
      o.encoding = e;
      o.root = ranks() - 1;
      Compositor comp(world(), w, h, o);
      const std::vector<Image> inputs = test::make_images(d, ranks(), [](int r) {
        return ImageSpec{test::kAllContents[static_cast<std::size_t>(r) % 5],
                         static_cast<std::uint64_t>(60 + r), 0.3};
      });
      const ReferenceImage ref =
          reference_composite(test::views(inputs), Mode::depth, {}, o.precision);
      std::vector<float> z(static_cast<std::size_t>(N), -1.0f);  // -1: never a result
      const bool has_output = !gather || rank() == o.root;
      comp.composite(inputs[static_cast<std::size_t>(rank())],
                     has_output ? ImageView(d, nullptr, z.data()) : ImageView());
      if (!has_output) continue;
      const Range r = gather ? Range{0, N} : comp.owned();
      std::int64_t wrong = 0;
      for (std::int64_t i = 0; i < N; ++i) {
        const double want =
            i >= r.begin && i < r.end ? ref.depth[static_cast<std::size_t>(i)] : -1.0;
        if (static_cast<double>(z[static_cast<std::size_t>(i)]) != want) ++wrong;
      }
      EXPECT_EQ(wrong, 0) << "pixels whose depth differs from the reference (or written outside "
                             "the result)";
    }
}

TEST(Sparse, InterleavingBalancesClusteredPixels) {
  for (const char* transport : kTransports) {
    Case c;
    c.width = 64;
    c.height = 64;
    c.transport = transport;
    c.region = Region::cluster;
    c.gather = true;
    // The rounds' balance: auto would give this small frame to the root among crowded ranks.
    c.strategy = Strategy{Strategy::Kind::bswap, {}};
    c.spec_of = [](int r) { return ImageSpec{Content::opaque, 77}; };
    Case i = c;
    i.interleave = true;
    SCOPED_TRACE(c.label());
    const Outcome plain = run_case(c), inter = run_case(i);
    EXPECT_TRUE(plain.ok && inter.ok);
    const FrameStats p = reduce_stats(world(), plain.sparse),
                     q = reduce_stats(world(), inter.sparse);
    int parts = 1;
    for (int k : resolve_k(c.strategy, ranks())) parts *= k;
    // Without interleaving the corner cluster (16 of 64 rows) falls on few pieces; with it every
    // rank blends about the same share. (Fold receivers blend a whole image either way, so the
    // balance is checked where nobody folds.)
    if (parts == ranks() && parts > 1) {
      EXPECT_LT(q.max_blended_pixels, p.max_blended_pixels);
      const double mean = static_cast<double>(q.blended_pixels) / parts;
      EXPECT_LE(static_cast<double>(q.max_blended_pixels), 1.5 * mean + 64);
    }
    EXPECT_LE(q.max_blended_pixels, p.max_blended_pixels);
  }
}

// One pair of compositors over several frames whose regions, contents and empty ranks change:
// no stale pixel of an earlier frame survives into a later one.
TEST(Sparse, FramesWithChangingRegions) {
  for (Mode mode : {Mode::z, Mode::over})
    for (const char* transport : kTransports)
      for (bool interleave : {false, true}) {
        Case c;
        c.image(33, 17, mode, mode == Mode::z ? ColorFormat::rgba8 : ColorFormat::rgba16f);
        c.output_depth = mode == Mode::z;
        c.order = test::random_order(ranks(), 4243);
        c.gather = !interleave;
        c.root = ranks() - 1;
        c.transport = transport;
        c.interleave = interleave;
        SCOPED_TRACE(c.label());
        std::unique_ptr<Compositor> sparse, dense;
        if (!make_compositors(c, sparse, dense)) continue;
        const Region frames[] = {Region::full,     Region::single_pixel, Region::empty_all,
                                 Region::disjoint, Region::random,       Region::full};
        for (int f = 0; f < 6; ++f) {
          SCOPED_TRACE("frame " + std::to_string(f));
          c.region = frames[f];
          c.seed = 10 + static_cast<std::uint64_t>(f);
          c.spec_of = [f](int r) {
            return ImageSpec{f % 2 ? Content::opaque : Content::sparse,
                             static_cast<std::uint64_t>(20 + f), 0.5};
          };
          EXPECT_TRUE(run_frame(c, *sparse, *dense).ok);
        }
      }
}

// An input whose rows lie at a pitch wider than the image (a tile of a larger framebuffer, read in
// place) composites to the bytes of the same pixels passed full-size, with valid regions too; the
// buffer ends right after the last row's image pixels (the sanitizer build sees any read past
// them), and it is not written. Sanitising such an input is refused on every rank.
TEST(Sparse, InputRowsAtAPitch) {
  const std::int64_t w = 37, h = 11, pitch = 50;
  for (Mode mode : {Mode::z, Mode::over})
    for (const char* transport : kTransports)
      for (const Encoding e : {Encoding::dense, Encoding::sparse}) {
        const ColorFormat fmt = mode == Mode::z ? ColorFormat::rgba8 : ColorFormat::rgba32f;
        const bool depth = mode != Mode::over;
        SCOPED_TRACE(std::string(to_string(mode)) + " " + transport + " " +
                     std::string(to_string(e)));
        CompositeOptions o;
        o.mode = mode;
        o.precision = fmt;
        o.encoding = e;
        o.transport = transport;
        o.root = ranks() - 1;
        Compositor c(world(), w, h, o);
        const std::vector<Image> inputs =
            test::make_images(ImageDesc{w, h, fmt, depth}, ranks(), [](int r) {
              return ImageSpec{Content::sparse, 61 + static_cast<std::uint64_t>(r), 0.5};
            });
        const ConstImageView mine = inputs[static_cast<std::size_t>(rank())].view();
        const std::size_t bpp = bytes_per_pixel(fmt);
        const std::size_t extent = static_cast<std::size_t>((h - 1) * pitch + w);
        std::vector<std::byte> colour(extent * bpp, std::byte{0x5a});
        std::vector<float> z(depth ? extent : 0, -7.0f);
        for (std::int64_t y = 0; y < h; ++y) {
          std::memcpy(colour.data() + static_cast<std::size_t>(y * pitch) * bpp,
                      mine.color() + static_cast<std::size_t>(y * w) * bpp,
                      static_cast<std::size_t>(w) * bpp);
          if (depth) std::copy_n(mine.depth() + y * w, w, z.data() + y * pitch);
        }
        const std::vector<std::byte> colour_before = colour;
        const std::vector<float> z_before = z;
        const ConstImageView pitched(ImageDesc{pitch, h, fmt, depth}, colour.data(),
                                     depth ? z.data() : nullptr);
        const bool root = rank() == o.root;
        for (const Rect valid : {Rect::full(w, h), Rect{3, 2, 29 - rank(), 7}}) {
          Image a(ImageDesc{w, h, fmt, depth}), b(ImageDesc{w, h, fmt, depth});
          c.composite(mine, root ? a.view() : ImageView(), valid);
          c.composite(pitched, root ? b.view() : ImageView(), valid);
          if (root) {
            EXPECT_EQ(std::memcmp(a.view().color(), b.view().color(),
                                  static_cast<std::size_t>(w * h) * bpp),
                      0)
                << "valid " << valid.to_string();
            if (depth) {
              EXPECT_EQ(std::memcmp(a.view().depth(), b.view().depth(),
                                    static_cast<std::size_t>(w * h) * 4),
                        0);
            }
          }
        }
        EXPECT_TRUE(colour == colour_before) << "the input was written";
        EXPECT_TRUE(std::equal(z.begin(), z.end(), z_before.begin(), [](float x, float y) {
          return std::memcmp(&x, &y, sizeof x) == 0;
        }));
        if (mode == Mode::over) {
          CompositeOptions so = o;
          so.sanitize = Sanitize::zero;
          Compositor s(world(), w, h, so);
          Image out(ImageDesc{w, h, fmt, depth});
          try {
            s.composite(pitched, root ? out.view() : ImageView());
            ADD_FAILURE() << "a pitched input was sanitised";
          } catch (const CollectiveError& err) {
            EXPECT_NE(std::string(err.what()).find("cannot be sanitised"), std::string::npos)
                << err.what();
          }
        }
      }
}

// An opaque scene through a narrower wire, gathered without depth: the result travels with alpha
// restored, in wider colour slots than the rounds' pieces, so a rank's result overlaps the bytes
// of pieces it gave away. Written before the peers that read those pieces in place were done, it
// corrupted them (found by RandomCombinations below: at 4 ranks, the last quarter of the result
// empty); the gather now waits for them. Every root, two frames each.
TEST(Sparse, OpaqueResultWithoutDepthWaitsForReaders) {
  for (int root = 0; root < ranks(); ++root)
    for (const char* transport : kTransports) {
      Case c;
      c.width = 40;
      c.height = 8;
      c.mode = Mode::z;
      c.precision = ColorFormat::rgba32f;
      c.output_depth = false;
      c.wire_color = ColorFormat::rgba8;
      c.opaque = true;
      c.strategy = Strategy{Strategy::Kind::bswap, {}};
      c.root = root;
      c.transport = transport;
      c.region = Region::border;
      c.seed = 70 + static_cast<std::uint64_t>(root);
      c.spec_of = [](int r) { return ImageSpec{r == 0 ? Content::opaque : Content::empty, 71}; };
      SCOPED_TRACE(c.label());
      std::unique_ptr<Compositor> sparse, dense;
      if (!make_compositors(c, sparse, dense)) return;
      for (int frame = 0; frame < 2; ++frame) run_frame(c, *sparse, *dense);
    }
}

// Random combinations of every dimension above at once (mode, precisions of input, work, wire
// and output, opaque colour, quantised depth, strategy, order, root, gather, transport, region,
// region-sized input, interleaving, contents and threads), so that options tested one at a time
// are also tested together: sparse equals dense bit for bit, and z mode with float depth equals
// the serial reference. Each case is a pure function of (seed, case number), both printed on
// failure; NUMACOMP_SOAK_CASES=N and NUMACOMP_SOAK_SEED=S run other or more of them.
TEST(Sparse, RandomCombinations) {
  const std::vector<Strategy> strategies = test::strategies_with_root(ranks());
  test::soak_cases(16, 0x50a4, [&](test::Rng& rng, std::uint64_t n, std::uint64_t seed) {
    auto pick = [&](int k) { return rng.below(k); };
    Case c;
    // Mostly small odd sizes; one case in four large enough that the threads split the work.
    const bool large = pick(4) == 0;
    c.width = large ? 257 + pick(80) : 1 + pick(45);
    c.height = large ? 255 + pick(40) : 1 + pick(33);
    const int mode = pick(20);
    c.mode = mode < 9 ? Mode::z : mode < 17 ? Mode::over : Mode::depth;
    c.precision = kFormats[pick(3)];
    c.input = kFormats[pick(3)];
    c.output = kFormats[pick(3)];
    c.output_depth = c.mode == Mode::depth || (c.mode == Mode::z && pick(3) != 0);
    // A wire no wider than the working precision, or none.
    const int wire = pick(4);
    if (wire < 3 && static_cast<int>(kFormats[wire]) <= static_cast<int>(c.precision))
      c.wire_color = kFormats[wire];
    c.opaque = c.mode == Mode::z && pick(4) == 0;
    // Quantised depth over a range that holds every generated depth ([0, 1], and -0).
    if (c.mode != Mode::over && pick(3) == 0) {
      c.wire_depth = pick(2) ? DepthWire::u16 : DepthWire::u24;
      c.near = -0.5 * rng.uniform();
      c.far = 1.0 + rng.uniform();
    }
    c.strategy = strategies[static_cast<std::size_t>(pick(static_cast<int>(strategies.size())))];
    c.order = order_variant(pick(3), hash_of_case(seed, n));
    c.root = pick(ranks());
    c.gather = pick(4) != 0;
    c.transport = kTransports[pick(2)];
    c.region = kRegions[pick(8)];
    c.windowed = pick(3) == 0;
    c.interleave = pick(3) == 0;
    c.threads = large ? 1 + pick(3) : 1;
    c.seed = hash_of_case(seed, n);
    const bool opaque = c.opaque;
    const std::uint64_t content_seed = rng.next(), contents = rng.next();
    const double active = 0.05 + 0.9 * rng.uniform();
    c.spec_of = [=](int r) {
      const int k = static_cast<int>((contents >> (3 * (r % 21))) & 7);
      const Content content =
          opaque ? (k % 2 ? Content::opaque : Content::empty) : test::kAllContents[k % 5];
      return ImageSpec{content, content_seed, active};
    };
    run_case(c);
  });
}

}  // namespace
}  // namespace numacomp
