// The engine where compositing is numerically fragile, under mpirun at P = 1, 2, 3, 4, 5,
// 8, on every strategy valid for P: alpha and colour exactly 0 and 1, HDR colour (65504 in half,
// 1e30 in float), denormal inputs, out-of-range premultiplied colour, infinite and NaN depth, depth
// ties and near-ties, 1x1 / 1xN / Nx1 images, and determinism across strategies, transports and
// rank counts.
//
// Every rank regenerates every rank's input (pure functions of rank and pixel) and the root checks.
// Bounds (docs/ACCURACY.md derives them):
//  - z mode selects fragments, so it is bit-exact: the expected result is computed here by the
//    rule itself (nearest depth wins; ties, +0 and -0 included, go to the earlier position in
//    visibility order; NaN and +infinity depth are no fragment, whatever their colour; -infinity
//    is nearest), not by reference_composite.
//  - over mode with colour in [0, 1]: test::over_tolerance(P, F) = 2 (P - 1) rho_F (1 + P rho_F)
//    (tests/test_util.hpp). With HDR colour, premultiplied colour is no longer <= alpha <= 1, but
//    every partial composite is at most M = the sum of the ranks' largest colours, so the colour
//    roundings (relative) are at most rho_F scaled by M' = 2^ceil(log2 M), and an alpha error
//    (<= rho_F, alpha stays in [0, 1]) multiplies a colour behind of at most M: the bound scales
//    to over_tolerance(P, F) * M'.
//  - Denormals: float sums of multiples of 2^-149 below 2^-125 are exact and 1 - a rounds to 1
//    for a < 2^-25, so a float composite of denormal inputs is exact; half subnormals (multiples
//    of 2^-24) composite to the exact sum of their units (the float blend is below the sum by less
//    than a quarter unit, which the rounding to half removes). Nothing flushes to zero.
#include <gtest/gtest.h>
#include <mpi.h>

#include <Imath/half.h>

#include <algorithm>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

using test::kFormats;
constexpr float kInf = std::numeric_limits<float>::infinity();
const float kNaN = std::numeric_limits<float>::quiet_NaN();

using test::rank;
using test::ranks;
using test::world;
bool is_root() {
  return rank() == 0;
}
// This rank's image of the per-rank inputs `in`.
ConstImageView own(const std::vector<Image>& in) {
  return in[static_cast<std::size_t>(rank())].view();
}

// Composites this rank's `input` with `o` (root 0); returns the root's result in format `out`
// (with depth when `out_depth`), an empty image elsewhere. Collective.
Image composite(const CompositeOptions& o, const ConstImageView& input, ColorFormat out,
                bool out_depth, Compositor* reuse = nullptr) {
  const ImageDesc& d = input.desc();
  Image result;
  if (rank() == o.root) result = Image(ImageDesc{d.width, d.height, out, out_depth});
  const ImageView view = rank() == o.root ? result.view() : ImageView{};
  if (reuse) {
    reuse->composite(input, view);
  } else {
    Compositor comp(world(), d.width, d.height, o);
    comp.composite(input, view);
  }
  return result;
}

CompositeOptions options(Mode m, ColorFormat p, const Strategy& s, std::vector<int> order = {},
                         std::string transport = "mpi") {
  CompositeOptions o;
  o.mode = m;
  o.precision = p;
  o.strategy = s;
  o.order = std::move(order);
  o.transport = std::move(transport);
  return o;
}

std::string what(const CompositeOptions& o) {
  std::ostringstream s;
  s << "P " << ranks() << " mode " << to_string(o.mode) << " precision " << to_string(o.precision)
    << " strategy " << o.strategy.to_string() << " transport " << o.transport << " order "
    << (o.order.empty() ? "identity" : test::to_string(o.order));
  return s.str();
}

// Builds every rank's image with fill(rank, pixel index, rng) -> (colour, depth); the images are in
// format f (colour stored through Image::set, i.e. converted from float by the library's rule).
template <class F>
std::vector<Image> make_inputs(std::int64_t w, std::int64_t h, ColorFormat f, bool depth,
                               std::uint64_t seed, F&& fill) {
  std::vector<Image> out;
  for (int r = 0; r < ranks(); ++r) {
    Image img(ImageDesc{w, h, f, depth});
    for (std::int64_t i = 0; i < w * h; ++i) {
      Rng rng(
          test::hash_of(seed, static_cast<std::uint64_t>(r) + 1, static_cast<std::uint64_t>(i)));
      float z = kInf;
      const Rgba32f c = fill(r, i, rng, z);
      img.set(i, c);
      if (depth) img.set_depth(i, z);
    }
    out.push_back(std::move(img));
  }
  return out;
}

// The z-mode rule, computed directly: per pixel, the nearest fragment in visibility order (strictly
// nearer replaces, so ties stay with the earlier position); NaN and +infinity depth are no
// fragment. The result has the inputs' format and depth, colour bits copied from the winner, and
// empty pixels (colour 0, depth +infinity) where nobody has a fragment.
Image expected_z(const std::vector<Image>& in, const std::vector<int>& order_in) {
  std::vector<int> order =
      order_in.empty() ? identity_order(static_cast<int>(in.size())) : order_in;
  const ImageDesc d = in[0].desc();
  Image out(ImageDesc{d.width, d.height, d.color, true});
  const std::size_t bpp = bytes_per_pixel(d.color);
  for (std::int64_t i = 0; i < d.pixels(); ++i) {
    int winner = -1;
    float best = kInf;
    for (int r : order) {
      const float z = in[static_cast<std::size_t>(r)].depth(i);
      if (std::isnan(z) || z == kInf) continue;
      if (winner < 0 || z < best) winner = r, best = z;
    }
    if (winner < 0) continue;  // out is empty there already
    std::memcpy(out.view().color() + i * bpp,
                in[static_cast<std::size_t>(winner)].view().color() + i * bpp, bpp);
    out.set_depth(i, best);
  }
  return out;
}

// Pixels whose colour or depth bits differ, with a description of the first few.
std::string bit_differences(const Image& got, const Image& want) {
  const std::size_t bpp = bytes_per_pixel(want.desc().color);
  std::ostringstream s;
  int bad = 0;
  for (std::int64_t i = 0; i < want.desc().pixels(); ++i) {
    const bool color =
        std::memcmp(got.view().color() + i * bpp, want.view().color() + i * bpp, bpp) != 0;
    const float gz = got.depth(i), wz = want.depth(i);
    const bool depth = std::bit_cast<std::uint32_t>(gz) != std::bit_cast<std::uint32_t>(wz);
    if (!color && !depth) continue;
    if (++bad <= 4) {
      const Rgba32f g = got.get(i), w = want.get(i);
      s << "  pixel " << i << ": got (" << g.r << ", " << g.g << ", " << g.b << ", " << g.a
        << ") z " << gz << ", want (" << w.r << ", " << w.g << ", " << w.b << ", " << w.a << ") z "
        << wz << "\n";
    }
  }
  if (bad == 0) return "";
  return std::to_string(bad) + " pixel(s) differ\n" + s.str();
}

double max_channel_difference(const Image& a, const Image& b) {
  double m = 0;
  for (std::int64_t i = 0; i < a.desc().pixels(); ++i)
    for (int c = 0; c < 4; ++c)
      m = std::max(m, std::abs(test::channel(a.view(), i, c) - test::channel(b.view(), i, c)));
  return m;
}

// --- alpha and colour exactly 0 and 1
// -------------------------------------------------------------

TEST(Extremes, AlphaAndColourZeroAndOne) {
  // Fragments with every channel 0, 1/2 or 1: empty, opaque white, opaque black, opaque magenta,
  // half-translucent grey-ish, translucent black.
  static const Rgba32f kSet[] = {{0, 0, 0, 0}, {1, 1, 1, 1},          {0, 0, 0, 1},
                                 {1, 0, 1, 1}, {0.5f, 0.5f, 0, 0.5f}, {0, 0, 0, 0.5f}};
  const std::int64_t w = 16, h = 8;
  const std::vector<int> order = test::random_order(ranks(), 77);
  for (ColorFormat f : kFormats) {
    const auto in = make_inputs(w, h, f, true, 11, [](int, std::int64_t, Rng& rng, float& z) {
      z = 0.25f * static_cast<float>(1 + rng.below(3));  // many ties
      return kSet[rng.below(6)];
    });
    const auto views = test::views(in);
    const ReferenceImage ref_over = reference_composite(views, Mode::over, order, f);
    const ReferenceImage ref_z = reference_composite(views, Mode::z, order, f);
    const Image want_z = expected_z(in, order);
    for (const Strategy& s : test::strategies_for(ranks())) {
      const CompositeOptions o = options(Mode::over, f, s, order);
      const Image out = composite(o, own(in), f, false);
      const CompositeOptions oz = options(Mode::z, f, s, order);
      const Image outz = composite(oz, own(in), f, true);
      if (!is_root()) continue;
      EXPECT_TRUE(test::matches_reference(out.view(), ref_over, {0, w * h}, Mode::over, f, ranks()))
          << what(o);
      // Exact where the front-most non-empty fragment is opaque (opaque f over anything == f, and
      // empty fragments in front change nothing), and where every fragment is empty.
      int inexact = 0;
      for (std::int64_t i = 0; i < w * h; ++i) {
        int front = -1;
        for (int r : order)
          if (in[static_cast<std::size_t>(r)].get(i).a > 0) {
            front = r;
            break;
          }
        const std::size_t bpp = bytes_per_pixel(f);
        if (front < 0) {
          const Rgba32f p = out.get(i);
          inexact += p.r != 0 || p.g != 0 || p.b != 0 || p.a != 0;
        } else if (in[static_cast<std::size_t>(front)].get(i).a == 1) {
          inexact +=
              std::memcmp(out.view().color() + i * bpp,
                          in[static_cast<std::size_t>(front)].view().color() + i * bpp, bpp) != 0;
        }
      }
      EXPECT_EQ(inexact, 0) << what(o);
      EXPECT_TRUE(test::matches_reference(outz.view(), ref_z, {0, w * h}, Mode::z, f, ranks()))
          << what(oz);
      EXPECT_EQ(bit_differences(outz, want_z), "") << what(oz);
    }
  }
}

// --- HDR colour and out-of-range premultiplied colour
// ----------------------------------------------

TEST(Extremes, HdrColourInHalfAndFloat) {
  const std::int64_t w = 12, h = 10;
  const int P = ranks();
  const std::vector<int> order = test::random_order(P, 5);
  struct Hdr {
    ColorFormat f;
    double max_colour;  // per rank
  };
  // Half: every partial sum stays <= 65504 (each rank at most 65504 / P), except the pixels whose
  // front fragment is an opaque 65504, which hides everything behind it exactly.
  for (const Hdr& c : {Hdr{ColorFormat::rgba16f, 65504.0 / P}, Hdr{ColorFormat::rgba32f, 1e30}}) {
    const int front = order[0];
    const auto in =
        make_inputs(w, h, c.f, true, 21, [&](int r, std::int64_t i, Rng& rng, float& z) {
          z = static_cast<float>(rng.uniform());
          if (i % 8 == 0 && r == front) return Rgba32f{65504.0f, 65504.0f, 65504.0f, 1.0f};
          const float a = static_cast<float>(rng.uniform());
          const float m = static_cast<float>(c.max_colour);
          // colour > alpha almost everywhere: the out-of-range rule (kept as is in float formats)
          return Rgba32f{m * static_cast<float>(rng.uniform()), m, m * 0.5f, a};
        });
    const auto views = test::views(in);
    const ReferenceImage ref = reference_composite(views, Mode::over, order, c.f);
    const ReferenceImage ref_z = reference_composite(views, Mode::z, order, c.f);
    const double M = std::max(65504.0, P * c.max_colour);
    const double tol = test::over_tolerance(P, c.f) * std::exp2(std::ceil(std::log2(M)));
    for (const Strategy& s : test::strategies_for(P)) {
      const CompositeOptions o = options(Mode::over, c.f, s, order);
      const Image out = composite(o, own(in), c.f, false);
      const CompositeOptions oz = options(Mode::z, c.f, s, order);
      const Image outz = composite(oz, own(in), c.f, true);
      if (!is_root()) continue;
      const test::Comparison cmp = test::compare_within(out.view(), ref, {0, w * h}, tol);
      EXPECT_TRUE(cmp.ok()) << what(o) << " tol " << tol << "\n" << cmp.summary();
      for (std::int64_t i = 0; i < w * h; i += 8) EXPECT_EQ(out.get(i).g, 65504.0f) << what(o);
      for (std::int64_t i = 0; i < w * h; ++i)
        ASSERT_TRUE(std::isfinite(out.get(i).r) && std::isfinite(out.get(i).g)) << what(o);
      EXPECT_TRUE(test::matches_reference(outz.view(), ref_z, {0, w * h}, Mode::z, c.f, P))
          << what(oz);
    }
  }
}

TEST(Extremes, OutOfRangeColourSaturatesInRgba8) {
  // rgba8 cannot hold colour > 1: conversion clamps each channel to 255, so a fragment with float
  // colour >= 1 and alpha < 1 arrives as colour 255 > alpha. The operator then saturates: every
  // blend with such a front or back gives 255 (f + round(...) >= 255), so the result colour is
  // exactly 255 wherever any fragment is present, while alpha accumulates as usual.
  const std::int64_t w = 9, h = 7;
  const auto in =
      make_inputs(w, h, ColorFormat::rgba32f, false, 31, [](int, std::int64_t i, Rng& rng, float&) {
        if (i % 5 == 0) return Rgba32f{0, 0, 0, 0};
        const float a = 0.05f + 0.9f * static_cast<float>(rng.uniform());
        return Rgba32f{1.0f + 100.0f * static_cast<float>(rng.uniform()), 3.0f, 1.0f, a};
      });
  const ReferenceImage ref =
      reference_composite(test::views(in), Mode::over, {}, ColorFormat::rgba8);
  for (const Strategy& s : test::strategies_for(ranks())) {
    const CompositeOptions o = options(Mode::over, ColorFormat::rgba8, s);
    const Image out = composite(o, own(in), ColorFormat::rgba8, false);
    if (!is_root()) continue;
    const double tol = test::over_tolerance(ranks(), ColorFormat::rgba8);
    int bad = 0;
    for (std::int64_t i = 0; i < w * h; ++i) {
      const Rgba8 p = out.view().pixels<Rgba8>()[i];
      const bool empty = i % 5 == 0;
      bad += empty ? (p.r | p.g | p.b | p.a) != 0 : (p.r != 255 || p.g != 255 || p.b != 255);
      bad += std::abs(p.a / 255.0 - ref.color[static_cast<std::size_t>(i)][3]) > tol;
    }
    EXPECT_EQ(bad, 0) << what(o);
  }
}

// --- denormals
// -------------------------------------------------------------------------------------

TEST(Extremes, DenormalInputsCompositeExactly) {
  const std::int64_t w = 8, h = 6;
  const float dmin = std::numeric_limits<float>::denorm_min();
  // Float: colour and alpha k * 2^-149, k < 1000, colour <= alpha.
  const auto inf =
      make_inputs(w, h, ColorFormat::rgba32f, false, 41, [&](int, std::int64_t, Rng& rng, float&) {
        const int a = rng.below(1000), c = a ? rng.below(a + 1) : 0;
        return Rgba32f{c * dmin, 0, a * dmin, a * dmin};
      });
  // Half: units of 2^-24 (subnormal), at most 40 per rank, so sums stay subnormal.
  std::vector<Image> inh;
  for (int r = 0; r < ranks(); ++r) {
    Image img(ImageDesc{w, h, ColorFormat::rgba16f, false});
    for (std::int64_t i = 0; i < w * h; ++i) {
      Rng rng(test::hash_of(42, static_cast<std::uint64_t>(r) + 1, static_cast<std::uint64_t>(i)));
      const auto a = static_cast<std::uint16_t>(rng.below(41));
      const auto c = static_cast<std::uint16_t>(a ? rng.below(a + 1) : 0);
      img.view().pixels<Rgba16f>()[i] = {c, 0, a, a};
    }
    inh.push_back(std::move(img));
  }
  const ReferenceImage reff =
      reference_composite(test::views(inf), Mode::over, {}, ColorFormat::rgba32f);
  for (const Strategy& s : test::strategies_for(ranks())) {
    const CompositeOptions of = options(Mode::over, ColorFormat::rgba32f, s);
    const Image outf = composite(of, own(inf), ColorFormat::rgba32f, false);
    const CompositeOptions oh = options(Mode::over, ColorFormat::rgba16f, s);
    const Image outh = composite(oh, own(inh), ColorFormat::rgba16f, false);
    const CompositeOptions o8 = options(Mode::over, ColorFormat::rgba8, s);
    const Image out8 = composite(o8, own(inf), ColorFormat::rgba8, false);
    if (!is_root()) continue;
    const test::Comparison cmp = test::compare_within(outf.view(), reff, {0, w * h}, 0.0, 0.0);
    EXPECT_TRUE(cmp.ok()) << what(of) << "\n" << cmp.summary();
    int bad = 0, nonzero = 0;
    for (std::int64_t i = 0; i < w * h; ++i) {
      std::uint32_t sc = 0, sa = 0;
      for (const Image& img : inh) {
        sc += img.view().pixels<Rgba16f>()[i].r;
        sa += img.view().pixels<Rgba16f>()[i].a;
      }
      const Rgba16f p = outh.view().pixels<Rgba16f>()[i];
      bad += p.r != sc || p.a != sa || p.b != sa || p.g != 0;
      nonzero += outf.get(i).a > 0;
      const Rgba8 q = out8.view().pixels<Rgba8>()[i];
      bad += (q.r | q.g | q.b | q.a) != 0;  // rgba8: below half a unit, so exactly 0
    }
    EXPECT_EQ(bad, 0) << what(oh);
    EXPECT_GT(nonzero, w * h / 2) << "denormal results flushed to zero: " << what(of);
  }
}

// --- depth: infinity, NaN, ties and near-ties
// -------------------------------------------------------

TEST(Depth, InfinityAndNanDepth) {
  // Every fragment has colour, also at NaN and +infinity depth, where it must not count.
  static const float kDepths[] = {kNaN, kInf, -kInf, 0.5f, 0.25f, kInf, kNaN};
  const std::int64_t w = 11, h = 7;
  const std::vector<int> order = test::random_order(ranks(), 9);
  for (ColorFormat f : kFormats) {
    const auto in = make_inputs(w, h, f, true, 51, [](int, std::int64_t, Rng& rng, float& z) {
      z = kDepths[rng.below(7)];
      const float a = 0.25f + 0.75f * static_cast<float>(rng.uniform());
      return Rgba32f{a * static_cast<float>(rng.uniform()), a, 0.5f * a, a};
    });
    const Image want = expected_z(in, order);
    for (const Strategy& s : test::strategies_for(ranks())) {
      const CompositeOptions o = options(Mode::z, f, s, order);
      const Image out = composite(o, own(in), f, true);
      if (!is_root()) continue;
      EXPECT_EQ(bit_differences(out, want), "") << what(o);
    }
  }
}

TEST(Depth, TiesAndNearTiesResolveByVisibilityOrder) {
  const float one = 1.0f, dmin = std::numeric_limits<float>::denorm_min();
  static const float kDepths[] = {0.0f,
                                  -0.0f,
                                  dmin,
                                  2 * dmin,
                                  FLT_MIN,
                                  std::nextafter(FLT_MIN, 0.0f),
                                  0.5f,
                                  std::nextafter(0.5f, 0.0f),
                                  std::nextafter(0.5f, 1.0f),
                                  std::nextafter(one, 0.0f),
                                  one,
                                  std::nextafter(one, 2.0f)};
  constexpr int kCount = sizeof kDepths / sizeof kDepths[0];
  const std::int64_t w = 13, h = 9;
  for (int variant = 0; variant < 2; ++variant) {
    const std::vector<int> order =
        variant == 0 ? std::vector<int>{} : test::random_order(ranks(), 1234);
    // Each pixel draws from a narrow window of the list, so neighbours one ulp apart and exact
    // ties (also +0 against -0) meet often.
    const auto in = make_inputs(w, h, ColorFormat::rgba32f, true, 61 + variant,
                                [](int, std::int64_t i, Rng& rng, float& z) {
                                  const int base = static_cast<int>(i % (kCount - 2));
                                  z = kDepths[base + rng.below(3)];
                                  const float a = static_cast<float>(rng.uniform());
                                  return Rgba32f{a * static_cast<float>(rng.uniform()), 0, a, a};
                                });
    const Image want = expected_z(in, order);
    const ReferenceImage ref =
        reference_composite(test::views(in), Mode::z, order, ColorFormat::rgba32f);
    for (const Strategy& s : test::strategies_for(ranks()))
      for (const char* transport : {"mpi", "shm"}) {
        const CompositeOptions o = options(Mode::z, ColorFormat::rgba32f, s, order, transport);
        const Image out = composite(o, own(in), ColorFormat::rgba32f, true);
        if (!is_root()) continue;
        EXPECT_EQ(bit_differences(out, want), "") << what(o);
        EXPECT_TRUE(test::matches_reference(out.view(), ref, {0, w * h}, Mode::z,
                                            ColorFormat::rgba32f, ranks()))
            << what(o);
      }
  }
}

// --- determinism
// -------------------------------------------------------------------------------------

// Eight layers, rank r holding the contiguous layers [8r/P, 8(r+1)/P) and handing over their z
// composite: the whole composite is then the same function of the eight layers at every P, so a
// bit-exact match with the serial composite of the layers means bit-identical across rank counts.
constexpr int kLayers = 8;

Image layer(int l, std::int64_t w, std::int64_t h, ColorFormat f) {
  Image img(ImageDesc{w, h, f, true});
  for (std::int64_t i = 0; i < w * h; ++i) {
    Rng rng(test::hash_of(71, static_cast<std::uint64_t>(l) + 1, static_cast<std::uint64_t>(i)));
    const int kind = rng.below(8);
    // Depths from a small set (ties between layers), sometimes NaN or +infinity (no fragment).
    const float z = kind == 0 ? kNaN : kind == 1 ? kInf : 0.125f * static_cast<float>(rng.below(5));
    const float a = static_cast<float>(rng.uniform());
    img.set(i,
            {a * static_cast<float>(rng.uniform()), a * static_cast<float>(rng.uniform()), 0, a});
    img.set_depth(i, z);
  }
  return img;
}

TEST(Determinism, ZModeBitIdenticalAcrossStrategiesTransportsAndRankCounts) {
  const std::int64_t w = 17, h = 5;
  const int P = ranks();
  if (P > kLayers) GTEST_SKIP() << "needs at most " << kLayers << " ranks";
  for (ColorFormat f : kFormats) {
    std::vector<Image> layers;
    for (int l = 0; l < kLayers; ++l) layers.push_back(layer(l, w, h, f));
    const Image want = expected_z(layers, {});
    const int l0 = rank() * kLayers / P, l1 = (rank() + 1) * kLayers / P;
    const Image mine = expected_z(std::vector<Image>(layers.begin() + l0, layers.begin() + l1), {});
    for (const Strategy& s : test::strategies_for(P))
      for (const char* transport : {"mpi", "shm"}) {
        const CompositeOptions o = options(Mode::z, f, s, {}, transport);
        Compositor comp(world(), w, h, o);
        const Image a = composite(o, mine.view(), f, true, &comp);
        const Image b = composite(o, mine.view(), f, true, &comp);
        if (!is_root()) continue;
        EXPECT_EQ(bit_differences(a, want), "") << what(o);
        EXPECT_EQ(bit_differences(b, a), "") << "second frame: " << what(o);
      }
  }
}

TEST(Determinism, OverModeRepeatsBitExactlyAndStrategiesAgreeWithinBound) {
  const std::int64_t w = 15, h = 9;
  const int P = ranks();
  const std::vector<int> order = test::random_order(P, 3);
  for (ColorFormat f : kFormats) {
    const auto in = test::make_images(ImageDesc{w, h, f, false}, P, [](int r) {
      return test::ImageSpec{r % 3 == 2 ? test::Content::sparse : test::Content::translucent, 81};
    });
    const ReferenceImage ref = reference_composite(test::views(in), Mode::over, order, f);
    std::vector<Image> results;
    std::vector<std::string> labels;
    for (const Strategy& s : test::strategies_for(P)) {
      Image by_transport[2];
      for (int t = 0; t < 2; ++t) {
        const CompositeOptions o = options(Mode::over, f, s, order, t == 0 ? "mpi" : "shm");
        Compositor comp(world(), w, h, o);
        const Image a = composite(o, own(in), f, false, &comp);
        const Image b = composite(o, own(in), f, false, &comp);
        const Image c = composite(o, own(in), f, false);
        if (!is_root()) continue;
        EXPECT_EQ(bit_differences(b, a), "") << "repeated frame: " << what(o);
        EXPECT_EQ(bit_differences(c, a), "") << "fresh compositor: " << what(o);
        EXPECT_TRUE(test::matches_reference(a.view(), ref, {0, w * h}, Mode::over, f, P))
            << what(o);
        by_transport[t] = a;
        if (t == 0) {
          results.push_back(a);
          labels.push_back(s.to_string());
        }
      }
      // The blend order is fixed by the plan, not by the transport or by arrival order.
      if (is_root()) {
        EXPECT_EQ(bit_differences(by_transport[1], by_transport[0]), "")
            << "mpi vs shm, " << s.to_string() << " " << to_string(f);
      }
    }
    if (!is_root()) continue;
    // Two strategies are each within tol of the reference, so within 2 tol of each other.
    const double bound = 2 * test::over_tolerance(P, f);
    double worst = 0;
    for (std::size_t i = 1; i < results.size(); ++i) {
      const double d = max_channel_difference(results[i], results[0]);
      worst = std::max(worst, d);
      EXPECT_LE(d, bound) << labels[i] << " vs " << labels[0] << " " << to_string(f);
    }
    std::printf("P %d %s over: max difference between strategies %.3g (bound %.3g)\n", P,
                std::string(to_string(f)).c_str(), worst, bound);
  }
}

// --- sizes
// -------------------------------------------------------------------------------------------

TEST(Extremes, TinyAndThinImages) {
  struct Size {
    std::int64_t w, h;
  };
  for (const Size sz : {Size{1, 1}, Size{1, 13}, Size{13, 1}})
    for (ColorFormat f : kFormats) {
      const auto in = test::make_images(ImageDesc{sz.w, sz.h, f, true}, ranks(), [](int r) {
        return test::ImageSpec{test::kAllContents[r % 5], 91};
      });
      const std::vector<int> order = test::random_order(ranks(), 17);
      for (const Mode m : {Mode::z, Mode::over}) {
        const ReferenceImage ref = reference_composite(test::views(in), m, order, f);
        for (const Strategy& s : test::strategies_for(ranks())) {
          const CompositeOptions o = options(m, f, s, order);
          const Image out = composite(o, own(in), f, m == Mode::z);
          if (!is_root()) continue;
          EXPECT_TRUE(test::matches_reference(out.view(), ref, {0, sz.w * sz.h}, m, f, ranks()))
              << sz.w << "x" << sz.h << " " << what(o);
        }
      }
    }
}

}  // namespace
}  // namespace numacomp
