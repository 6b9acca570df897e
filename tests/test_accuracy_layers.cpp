// Many thin layers: 64 oversubscribed ranks, each one layer of alpha 1/255 or 1e-4, on
// 8x8 and 1x1 images; the accumulated opacity must match the float64 reference within the bound
// derived below for each format, and 8-bit blending must not drift on generic inputs.
//
// The bound on the accumulated opacity (alpha channel). Every result pixel is a tree of P - 1
// blends a = a_F + (1 - a_F) a_B. If the operands carry errors e_F, e_B (computed = exact + e),
// the exact blend of the computed operands differs from the exact blend of the exact ones by
//   e_F (1 - a_B^computed) + e_B (1 - a_F^exact),
// whose size is at most |e_F| + |e_B| because every alpha stays in [0, 1] (the roundings are
// monotonic). So the final error is at most the sum of the P - 1 local rounding errors, with no
// second-order terms. A node's alpha is at most the final alpha A (a sub-run of the layers is at
// most as opaque as all of them), computed at most A + E, written A' = 1.05 A (E < 5% of A here,
// as the bounds themselves show). The local rounding error of one blend is at most:
//   rgba8:   half a unit, 1/510 (one round to nearest; alpha never saturates);
//   rgba32f: |fl(1 - a_F) - (1 - a_F)| <= 2^-25 (exact by Sterbenz when a_F >= 1/2), times
//            a_B <= A', plus the product's and the sum's roundings, u A' each (u = 2^-24):
//            2.5 u A' <= 3 u A', plus 3 * 2^-150 should anything be subnormal;
//   rgba16f: the float blend of half operands (3 u A'), then one rounding to half: 2^-11 of the
//            value while it is a normal half, or 2^-25 (half the subnormal spacing 2^-24).
//   So E(P, F) = (P - 1) (rel_F A' + abs_F), rel/abs = 0/(1/510), 3u/(3 * 2^-150),
//   (2^-11 + 3u)/2^-25.
// The colour channels are checked against test::over_tolerance(P, F) (tests/test_util.hpp).
//
// Drift. Round to nearest has no bias per blend, so on generic inputs (alpha uniform) the mean
// signed error over many pixels stays within half a unit of 1/255; a truncating rule would drift by
// many units, which the test also computes to show it can tell. Thin equal layers are different:
// each blend's exact contribution (1 - A) / 255 is just below one unit and rounds up every time,
// a bias no rounding rule of an 8-bit accumulator avoids; it is measured and printed here, stays
// within E(P, rgba8), and docs/ACCURACY.md says what to use instead (rgba16f).
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

using test::kFormats;

using test::rank;
using test::ranks;
using test::world;

double alpha_bound(int P, ColorFormat f, double A) {
  const double u = std::ldexp(1.0, -24), Ap = 1.05 * A;
  switch (f) {
    case ColorFormat::rgba8:
      return (P - 1) / 510.0;
    case ColorFormat::rgba16f:
      return (P - 1) * ((std::ldexp(1.0, -11) + 3 * u) * Ap + std::ldexp(1.0, -25));
    case ColorFormat::rgba32f:
      return (P - 1) * (3 * u * Ap + 3 * std::ldexp(1.0, -150));
  }
  return 0;
}

std::vector<Strategy> strategies() {
  std::vector<Strategy> s = {Strategy::parse("bswap"), Strategy::parse("direct")};
  if (ranks() == 64) {
    s.push_back(Strategy::parse("radixk:4,4,4"));
    s.push_back(Strategy::parse("radixk:8,8"));
  }
  return s;
}

// Rank r's layer: every pixel alpha `a`, colour a * (a fraction that depends on pixel and rank).
Image thin_layer(std::int64_t w, std::int64_t h, float a, int r) {
  Image img(ImageDesc{w, h, ColorFormat::rgba32f, false});
  for (std::int64_t i = 0; i < w * h; ++i) {
    Rng rng(test::hash_of(101, static_cast<std::uint64_t>(r) + 1, static_cast<std::uint64_t>(i)));
    img.set(i,
            {a * static_cast<float>(rng.uniform()), a, a * static_cast<float>(rng.uniform()), a});
  }
  return img;
}

Image composite(const CompositeOptions& o, const Image& input) {
  const ImageDesc& d = input.desc();
  Compositor comp(world(), d.width, d.height, o);
  Image out;
  if (rank() == o.root) out = Image(ImageDesc{d.width, d.height, o.precision, false});
  comp.composite(input, rank() == o.root ? out.view() : ImageView{});
  return out;
}

TEST(Layers, AccumulatedOpacityWithinTheDerivedBound) {
  const int P = ranks();
  struct Size {
    std::int64_t w, h;
  };
  for (const float a : {1.0f / 255.0f, 1e-4f})
    for (const Size sz : {Size{8, 8}, Size{1, 1}}) {
      std::vector<Image> layers;
      for (int r = 0; r < P; ++r) layers.push_back(thin_layer(sz.w, sz.h, a, r));
      const auto views = test::views(layers);
      const ReferenceImage truth = reference_composite(views, Mode::over, {}, ColorFormat::rgba32f);
      for (ColorFormat f : kFormats) {
        const ReferenceImage ref = reference_composite(views, Mode::over, {}, f);
        Image mine(ImageDesc{sz.w, sz.h, f, false});
        convert(layers[static_cast<std::size_t>(rank())], mine.view());
        for (const Strategy& s : strategies()) {
          CompositeOptions o;
          o.mode = Mode::over;
          o.precision = f;
          o.strategy = s;
          o.transport = "mpi";
          const Image out = composite(o, mine);
          if (rank() != 0) continue;
          double worst_ratio = -1, worst = 0, bound_at_worst = 0, mean = 0, vs_truth = 0;
          for (std::int64_t i = 0; i < sz.w * sz.h; ++i) {
            const double A = ref.color[static_cast<std::size_t>(i)][3];
            const double e = test::channel(out.view(), i, 3) - A;
            const double bound = alpha_bound(P, f, A);
            EXPECT_LE(std::abs(e), bound)
                << "alpha " << a << " " << sz.w << "x" << sz.h << " " << to_string(f) << " "
                << s.to_string() << " pixel " << i << ": out " << A + e << " ref " << A;
            if (std::abs(e) / bound > worst_ratio)
              worst_ratio = std::abs(e) / bound, worst = std::abs(e), bound_at_worst = bound;
            mean += e;
            vs_truth = std::max(vs_truth, std::abs(test::channel(out.view(), i, 3) -
                                                   truth.color[static_cast<std::size_t>(i)][3]));
          }
          mean /= static_cast<double>(sz.w * sz.h);
          EXPECT_TRUE(test::matches_reference(out.view(), ref, {0, sz.w * sz.h}, Mode::over, f, P))
              << "colour, alpha " << a << " " << to_string(f) << " " << s.to_string();
          std::printf(
              "alpha %-9.3g %lldx%lld %-7s %-14s opacity %.6g: max |err| %.3g (bound %.3g), mean "
              "%+.3g (%+.2f units of 1/255); vs unrounded inputs %.3g\n",
              a, static_cast<long long>(sz.w), static_cast<long long>(sz.h),
              std::string(to_string(f)).c_str(), s.to_string().c_str(), ref.color[0][3], worst,
              bound_at_worst, mean, mean * 255, vs_truth);
          // rgba8 cannot hold 1e-4 (0.0255 of a unit rounds to 0): the layers vanish, exactly as
          // the reference of the rounded inputs says, while the unrounded opacity is ~1.6 units.
          if (f == ColorFormat::rgba8 && a < 1.0f / 255.0f) {
            EXPECT_EQ(test::channel(out.view(), 0, 3), 0.0);
            EXPECT_GT(truth.color[0][3] * 255, 1.5);
          }
        }
      }
    }
}

// Serial back-to-front composite with a truncating 8-bit rule, f + floor((255 - fa) b / 255):
// what the drift test would see from a biased implementation.
Rgba8 truncating_over(Rgba8 f, Rgba8 b) {
  auto ch = [&](std::uint8_t fc, std::uint8_t bc) {
    const std::uint32_t s = fc + (255u - f.a) * bc / 255u;
    return static_cast<std::uint8_t>(std::min(s, 255u));
  };
  return {ch(f.r, b.r), ch(f.g, b.g), ch(f.b, b.b), ch(f.a, b.a)};
}

TEST(Layers, Rgba8HasNoSystematicDriftOnGenericInputs) {
  const int P = ranks();
  const std::int64_t w = 8, h = 8;
  constexpr int kTrials = 4;
  for (const Strategy& s : strategies()) {
    double sum = 0, sum_trunc = 0;
    std::int64_t n = 0;
    for (int t = 0; t < kTrials; ++t) {
      const auto in = test::make_images(ImageDesc{w, h, ColorFormat::rgba8, false}, P, [&](int) {
        return test::ImageSpec{test::Content::translucent, 200 + static_cast<std::uint64_t>(t)};
      });
      CompositeOptions o;
      o.mode = Mode::over;
      o.precision = ColorFormat::rgba8;
      o.strategy = s;
      o.transport = "mpi";
      const Image out = composite(o, in[static_cast<std::size_t>(rank())]);
      if (rank() != 0) continue;
      const ReferenceImage ref =
          reference_composite(test::views(in), Mode::over, {}, ColorFormat::rgba8);
      for (std::int64_t i = 0; i < w * h; ++i) {
        Rgba8 acc = in[static_cast<std::size_t>(P - 1)].view().pixels<Rgba8>()[i];
        for (int r = P - 2; r >= 0; --r)
          acc = truncating_over(in[static_cast<std::size_t>(r)].view().pixels<Rgba8>()[i], acc);
        const std::uint8_t tr[4] = {acc.r, acc.g, acc.b, acc.a};
        for (int c = 0; c < 4; ++c) {
          const double want = ref.color[static_cast<std::size_t>(i)][static_cast<std::size_t>(c)];
          sum += test::channel(out.view(), i, c) - want;
          sum_trunc += tr[c] / 255.0 - want;
          ++n;
        }
      }
    }
    if (rank() != 0) continue;
    const double mean = sum / n * 255, mean_trunc = sum_trunc / n * 255;
    std::printf("rgba8 drift, %s, %lld channels: mean %+.3f units (truncating rule: %+.3f)\n",
                s.to_string().c_str(), static_cast<long long>(n), mean, mean_trunc);
    EXPECT_LE(std::abs(mean), 0.5) << s.to_string();
    if (P >= 8) {
      EXPECT_GT(std::abs(mean_trunc), 0.5) << "the test cannot tell a biased rule";
    }
  }
}

}  // namespace
}  // namespace numacomp
