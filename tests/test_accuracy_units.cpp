// Accuracy pieces in one process (fast tier): the input checks and sanitising of
// runtime/sanitize.hpp, the mergeable metrics of runtime/metrics.hpp, and the scenes, variants and
// plot of `numacomp bench --accuracy`, plus the operators' rules at the extremes that the engine
// tests (test_accuracy_extremes.cpp) then check end to end.
#include <gtest/gtest.h>

#include <Imath/half.h>

#include <bit>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "apps/accuracy.hpp"
#include "apps/accuracy_plot.hpp"
#include "apps/accuracy_scenes.hpp"
#include "runtime/error.hpp"
#include "runtime/half.hpp"
#include "runtime/metrics.hpp"
#include "runtime/operators.hpp"
#include "runtime/reference.hpp"
#include "runtime/sanitize.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
const float kNaN = std::numeric_limits<float>::quiet_NaN();

Image filled(std::int64_t w, std::int64_t h, ColorFormat f, Rgba32f c, bool depth = false) {
  Image img(ImageDesc{w, h, f, depth});
  for (std::int64_t i = 0; i < img.desc().pixels(); ++i) img.set(i, c);
  return img;
}

void set_raw_half(Image& img, std::int64_t i, int ch, std::uint16_t bits) {
  img.view().pixels<std::uint16_t>()[4 * i + ch] = bits;
}
void set_raw_float(Image& img, std::int64_t i, int ch, float v) {
  img.view().pixels<float>()[4 * i + ch] = v;
}

// --- count_nonfinite ---------------------------------------------------------------------------

TEST(CountNonfinite, CleanImagesOfEveryFormatAreOk) {
  for (ColorFormat f : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
    Image img = test::make_image(ImageDesc{37, 11, f, false}, {test::Content::translucent, 3}, 0);
    for (ColorFormat p : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
      const NonFiniteCount c = count_nonfinite(img.view(), p);
      EXPECT_TRUE(c.ok()) << to_string(f) << " at " << to_string(p);
      EXPECT_EQ(c.pixels, 37 * 11);
      EXPECT_EQ(c.first, -1);
    }
  }
}

TEST(CountNonfinite, FloatNanInfinityAndHalfOverflow) {
  // 600 pixels: more than two scan blocks (256), bad pixels at block edges and the very end.
  Image img = filled(600, 1, ColorFormat::rgba32f, {0.25f, 0.25f, 0.25f, 0.5f});
  set_raw_float(img, 255, 3, kNaN);                            // NaN alpha, end of block 0
  set_raw_float(img, 256, 0, kInf);                            // +inf colour, next block
  set_raw_float(img, 256, 1, kNaN);                            // ... and NaN: counts as NaN
  set_raw_float(img, 300, 2, -kInf);                           // -inf
  set_raw_float(img, 400, 0, 65520.0f);                        // rounds to inf in half
  set_raw_float(img, 401, 0, -65520.0f);                       // and its negative
  set_raw_float(img, 402, 0, std::nextafter(65520.0f, 0.0f));  // largest that does not
  set_raw_float(img, 599, 1, -std::numeric_limits<float>::signaling_NaN());
  // The boundary is Imath's rounding: 65520 is the first float that becomes half infinity.
  ASSERT_TRUE(std::isinf(static_cast<float>(Imath::half(65520.0f))));
  ASSERT_EQ(static_cast<float>(Imath::half(std::nextafter(65520.0f, 0.0f))), 65504.0f);

  const NonFiniteCount f = count_nonfinite(img.view(), ColorFormat::rgba32f);
  EXPECT_EQ(f.count, 4);  // overflow only matters for a half working format
  EXPECT_EQ(f.nan, 3);
  EXPECT_EQ(f.infinite, 1);
  EXPECT_EQ(f.overflow, 0);
  EXPECT_EQ(f.first, 255);
  EXPECT_TRUE(std::isnan(f.first_value.a));
  EXPECT_EQ(f.first_value.r, 0.25f);

  const NonFiniteCount h = count_nonfinite(img.view(), ColorFormat::rgba16f);
  EXPECT_EQ(h.count, 6);
  EXPECT_EQ(h.overflow, 2);
  EXPECT_EQ(count_nonfinite(img.view(), ColorFormat::rgba8).count, 4);

  // Ranges: only the pixels asked about.
  EXPECT_EQ(count_nonfinite(img.view(), ColorFormat::rgba32f, 0, 255).count, 0);
  const NonFiniteCount tail = count_nonfinite(img.view(), ColorFormat::rgba32f, 257, 600);
  EXPECT_EQ(tail.count, 2);
  EXPECT_EQ(tail.first, 300);
  EXPECT_EQ(tail.first_value.b, -kInf);
  EXPECT_THROW(count_nonfinite(img.view(), ColorFormat::rgba32f, 10, 601), Error);
}

TEST(CountNonfinite, HalfInputs) {
  Image img = filled(5, 3, ColorFormat::rgba16f, {0.5f, 0.5f, 0.5f, 1.0f});
  set_raw_half(img, 7, 0, 0x7c00);   // +inf
  set_raw_half(img, 9, 3, 0xfe00);   // NaN (negative sign bit)
  set_raw_half(img, 10, 1, 0x7bff);  // 65504: largest finite, fine
  set_raw_half(img, 11, 2, 0x0001);  // smallest subnormal, fine
  for (ColorFormat p : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
    const NonFiniteCount c = count_nonfinite(img.view(), p);
    EXPECT_EQ(c.count, 2);
    EXPECT_EQ(c.infinite, 1);
    EXPECT_EQ(c.nan, 1);
    EXPECT_EQ(c.overflow, 0);  // a half input cannot overflow any working format
    EXPECT_EQ(c.first, 7);
    EXPECT_EQ(c.first_value.r, kInf);
  }
}

TEST(CountNonfinite, ValidRegion) {
  // Full-size input with a valid rectangle: bad pixels outside it are never read, so not counted.
  Image img = filled(8, 6, ColorFormat::rgba32f, {0, 0, 0, 0});
  set_raw_float(img, 0, 0, kNaN);          // (0, 0): outside
  set_raw_float(img, 2 * 8 + 3, 3, kNaN);  // (3, 2): inside
  set_raw_float(img, 4 * 8 + 5, 1, kInf);  // (5, 4): inside
  set_raw_float(img, 4 * 8 + 6, 1, kInf);  // (6, 4): outside (x 6 >= 2 + 4)
  const Rect valid{2, 1, 4, 4};
  const NonFiniteCount c = count_nonfinite(img.view(), ColorFormat::rgba32f, valid);
  EXPECT_EQ(c.pixels, 16);
  EXPECT_EQ(c.count, 2);
  EXPECT_EQ(c.first, 2 * 8 + 3);
  // A windowed input (exactly the rectangle's size): all of it.
  Image win = filled(4, 4, ColorFormat::rgba32f, {0, 0, 0, 0});
  set_raw_float(win, 15, 0, kNaN);
  EXPECT_EQ(count_nonfinite(win.view(), ColorFormat::rgba32f, valid).first, 15);
  EXPECT_EQ(count_nonfinite(img.view(), ColorFormat::rgba32f, Rect{}).count, 0);
  EXPECT_THROW(count_nonfinite(img.view(), ColorFormat::rgba32f, Rect{6, 0, 4, 2}), Error);
}

TEST(CountNonfinite, DescribeNamesCountsAndTheFirstPixel) {
  Image img = filled(10, 4, ColorFormat::rgba32f, {0, 0, 0, 0});
  set_raw_float(img, 17, 0, kNaN);
  set_raw_float(img, 18, 3, kInf);
  set_raw_float(img, 30, 2, 1e6f);
  const NonFiniteCount c = count_nonfinite(img.view(), ColorFormat::rgba16f);
  const std::string s = c.describe(10, ColorFormat::rgba16f);
  EXPECT_NE(s.find("3 of 40 pixel(s)"), std::string::npos) << s;
  EXPECT_NE(s.find("1 NaN, 1 infinite, 1 too large for rgba16f"), std::string::npos) << s;
  EXPECT_NE(s.find("pixel 17 (x 7, y 1) = (nan, 0, 0, 0)"), std::string::npos) << s;
}

// The check runs on every frame; it must cost about one read of the input. Measured and printed
// (a wall-clock assertion would be flaky on a shared machine); docs/ACCURACY.md quotes it.
TEST(CountNonfinite, OnePassThroughput) {
  Image img = test::make_image(ImageDesc{2048, 1024, ColorFormat::rgba32f, false},
                               {test::Content::translucent, 5}, 0);
  const auto t0 = std::chrono::steady_clock::now();
  std::int64_t bad = 0;
  constexpr int kReps = 5;
  for (int r = 0; r < kReps; ++r) bad += count_nonfinite(img.view(), ColorFormat::rgba16f).count;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(bad, 0);
  const double gbs = kReps * static_cast<double>(img.desc().color_bytes()) / s / 1e9;
  std::printf("count_nonfinite: rgba32f 2048x1024 in %.3f ms (%.1f GB/s)\n", 1e3 * s / kReps, gbs);
  RecordProperty("count_nonfinite_GBps", std::to_string(gbs));
}

// --- sanitize ----------------------------------------------------------------------------------

TEST(Sanitize, ZeroKeepsGoodChannelsAndClampsInfinityToTheFormat) {
  Image img = filled(4, 1, ColorFormat::rgba32f, {0.1f, 0.2f, 0.3f, 0.4f}, true);
  img.set_depth(0, 0.5f);
  set_raw_float(img, 0, 0, kNaN);
  set_raw_float(img, 1, 1, kInf);
  set_raw_float(img, 2, 2, -kInf);
  set_raw_float(img, 3, 0, 7e4f);  // overflow for half
  const NonFiniteCount c = sanitize(img.view(), ColorFormat::rgba16f, Sanitize::zero);
  EXPECT_EQ(c.count, 4);
  EXPECT_EQ(c.nan, 1);
  EXPECT_EQ(c.overflow, 1);
  const Rgba32f p0 = img.get(0), p1 = img.get(1), p2 = img.get(2), p3 = img.get(3);
  EXPECT_EQ(p0.r, 0.0f);
  EXPECT_EQ(p0.g, 0.2f);
  EXPECT_EQ(p0.a, 0.4f);
  EXPECT_EQ(img.depth(0), 0.5f);  // zero leaves depth alone
  EXPECT_EQ(p1.g, 65504.0f);      // the largest half, as the working format is half
  EXPECT_EQ(p2.b, -65504.0f);     // sign kept
  EXPECT_EQ(p3.r, 65504.0f);
  EXPECT_TRUE(count_nonfinite(img.view(), ColorFormat::rgba16f).ok());

  // Alpha is a coverage, not a colour: infinite alpha becomes 1 (negative: 0), keeping the next
  // blend's transmittance 1 - alpha finite.
  Image f = filled(2, 1, ColorFormat::rgba32f, {kInf, 0, 0, kInf});
  set_raw_float(f, 1, 3, -kInf);
  sanitize(f.view(), ColorFormat::rgba32f, Sanitize::zero);
  EXPECT_EQ(f.get(0).r, FLT_MAX);
  EXPECT_EQ(f.get(0).a, 1.0f);
  EXPECT_EQ(f.get(1).a, 0.0f);
  Image hf = filled(1, 1, ColorFormat::rgba16f, {0, 0, 0, 0});
  set_raw_half(hf, 0, 3, 0x7c00);
  set_raw_half(hf, 0, 0, 0xfc00);
  sanitize(hf.view(), ColorFormat::rgba16f, Sanitize::zero);
  EXPECT_EQ(hf.get(0).a, 1.0f);
  EXPECT_EQ(hf.get(0).r, -65504.0f);
}

TEST(Sanitize, EmptyClearsThePixelAndItsDepth) {
  Image img = filled(3, 1, ColorFormat::rgba16f, {0.25f, 0.25f, 0.25f, 0.5f}, true);
  for (int i = 0; i < 3; ++i) img.set_depth(i, 0.25f);
  set_raw_half(img, 1, 3, 0x7e00);  // NaN alpha
  const NonFiniteCount c = sanitize(img.view(), ColorFormat::rgba32f, Sanitize::empty);
  EXPECT_EQ(c.count, 1);
  EXPECT_EQ(c.first, 1);
  const Rgba32f p = img.get(1);
  EXPECT_EQ(p.r + p.g + p.b + p.a, 0.0f);
  EXPECT_EQ(img.depth(1), kInf);
  EXPECT_EQ(img.get(0).a, 0.5f);
  EXPECT_EQ(img.depth(2), 0.25f);
}

TEST(Sanitize, OffOnlyCountsAndRegionsAreRespected) {
  Image img = filled(4, 4, ColorFormat::rgba32f, {0, 0, 0, 0});
  set_raw_float(img, 0, 0, kNaN);
  set_raw_float(img, 5, 0, kNaN);
  EXPECT_EQ(sanitize(img.view(), ColorFormat::rgba32f, Sanitize::off).count, 2);
  EXPECT_TRUE(std::isnan(img.get(0).r));
  // Region {1,1,2,2} holds pixel 5 only.
  EXPECT_EQ(sanitize(img.view(), ColorFormat::rgba32f, Sanitize::zero, Rect{1, 1, 2, 2}).count, 1);
  EXPECT_EQ(img.get(5).r, 0.0f);
  EXPECT_TRUE(std::isnan(img.get(0).r));
  EXPECT_EQ(parse_sanitize("empty"), Sanitize::empty);
  EXPECT_EQ(to_string(Sanitize::zero), "zero");
  EXPECT_THROW(parse_sanitize("clamp"), Error);
}

// --- operators at the extremes (the engine tests repeat these end to end) ------------------------

TEST(Extremes, OutOfRangePremultipliedRule) {
  // rgba8: colour > alpha saturates at 255 per channel (f + round((255 - fa) b / 255), then min).
  const Rgba8 f{200, 10, 0, 100}, b{200, 200, 255, 255};
  const Rgba8 o = over(f, b);
  EXPECT_EQ(o.r, 255);                             // 200 + round(155 * 200 / 255) = 322
  EXPECT_EQ(o.g, 10 + div255_round(155u * 200u));  // in range: the plain rule
  EXPECT_EQ(o.a, 255);                             // 100 + 155 = 255
  // Conversion to rgba8 clamps each channel on its own: colour > alpha stays colour > alpha.
  Image fi = filled(1, 1, ColorFormat::rgba32f, {0.8f, 1.5f, -0.25f, 0.5f});
  Image q(ImageDesc{1, 1, ColorFormat::rgba8, false});
  convert(fi.view(), q.view());
  const Rgba8 qp = q.view().pixels<Rgba8>()[0];
  EXPECT_EQ(qp.r, 204);
  EXPECT_EQ(qp.g, 255);
  EXPECT_EQ(qp.b, 0);
  EXPECT_EQ(qp.a, 128);
  // Float formats keep it as is: emissive (alpha 0, colour > 0) adds light.
  const Rgba32f e = over(Rgba32f{0.5f, 2.0f, 0, 0}, Rgba32f{0.25f, 0.25f, 0.25f, 0.5f});
  EXPECT_EQ(e.r, 0.75f);
  EXPECT_EQ(e.g, 2.25f);
  EXPECT_EQ(e.a, 0.5f);
}

TEST(Extremes, HdrAndDenormalsInOver) {
  // Half: 65504 is exact and survives an opaque blend; a translucent sum beyond it rounds to inf.
  const Rgba16f big{float_to_half(65504.0f), float_to_half(65504.0f), 0, float_to_half(1.0f)};
  const Rgba16f any{float_to_half(1000.0f), 0, 0, float_to_half(0.5f)};
  EXPECT_EQ(half_to_float(over(big, any).r), 65504.0f);
  const Rgba16f half_big{float_to_half(65504.0f), 0, 0, float_to_half(0.5f)};
  EXPECT_TRUE(std::isinf(half_to_float(
      over(half_big, Rgba16f{float_to_half(65504.0f), 0, 0, float_to_half(1.0f)}).r)));
  // Float: 1e30 colour composites like any value (relative error of one blend <= 3 u).
  const Rgba32f f{1e30f, 0, 0, 0.25f}, b{1e30f, 0, 0, 1.0f};
  const double want = 1e30 + 0.75 * static_cast<double>(1e30f);
  EXPECT_NEAR(over(f, b).r, want, want * 3 * std::ldexp(1.0, -24));
  // Denormals are numbers like any other: no flush to zero (the build does not use -ffast-math).
  const float d = std::numeric_limits<float>::denorm_min() * 1000;
  const Rgba32f o = over(Rgba32f{d, 0, 0, d}, Rgba32f{d, d, 0, d});
  EXPECT_GT(o.r, d);
  EXPECT_EQ(o.g, d);
  const Rgba16f hd = over(Rgba16f{0x0001, 0, 0, 0x0001}, Rgba16f{0x0003, 0, 0, 0x0003});
  EXPECT_EQ(hd.r, 0x0004);  // 2^-24 + (1 - 2^-24) 3 * 2^-24 rounds to 4 * 2^-24
}

// --- metrics -----------------------------------------------------------------------------------

TEST(Metrics, WholeImageEqualsCompareAndBandsMerge) {
  const ImageDesc d{23, 17, ColorFormat::rgba32f, true};
  const auto inputs = test::make_images(d, 3, [](int r) {
    return test::ImageSpec{r == 1 ? test::Content::sparse : test::Content::translucent, 9};
  });
  for (ColorFormat f : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
    for (Mode m : {Mode::z, Mode::over}) {
      const ReferenceImage ref =
          reference_composite(test::views(inputs), m, {}, ColorFormat::rgba32f);
      // A result in format f: the reference rounded (so errors of every size appear).
      Image out(ImageDesc{d.width, d.height, f, m == Mode::z});
      for (std::int64_t i = 0; i < d.pixels(); ++i) {
        const auto& c = ref.color[static_cast<std::size_t>(i)];
        out.set(i, {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]),
                    static_cast<float>(c[3])});
        if (m == Mode::z) out.set_depth(i, i % 5 ? static_cast<float>(ref.depth[i]) : 7.0f);
      }
      const ErrorStats want = compare(out.view(), ref);
      ErrorSums whole;
      whole.add(out.view(), ref);
      const ErrorStats got = whole.stats(f);
      EXPECT_EQ(got.max_abs, want.max_abs);
      EXPECT_EQ(got.rmse, want.rmse);
      EXPECT_EQ(got.psnr, want.psnr);
      EXPECT_EQ(got.max_ulp, want.max_ulp);
      EXPECT_EQ(got.mean_ulp, want.mean_ulp);
      EXPECT_EQ(got.depth_mismatches, want.depth_mismatches);

      // Band by band (uneven bands), merged: the same up to summation order.
      ErrorSums merged;
      for (std::int64_t y0 = 0; y0 < d.height; y0 += 5) {
        const std::int64_t y1 = std::min<std::int64_t>(d.height, y0 + 5);
        ReferenceImage band;
        band.width = d.width;
        band.height = y1 - y0;
        band.color.assign(ref.color.begin() + y0 * d.width, ref.color.begin() + y1 * d.width);
        if (!ref.depth.empty())
          band.depth.assign(ref.depth.begin() + y0 * d.width, ref.depth.begin() + y1 * d.width);
        merged.add(row_band(out.view(), y0, y1), band);
      }
      const ErrorStats mg = merged.stats(f);
      EXPECT_EQ(mg.max_abs, want.max_abs);
      EXPECT_NEAR(mg.rmse, want.rmse, 1e-12 * (1 + want.rmse));
      EXPECT_NEAR(mg.mean_ulp, want.mean_ulp, 1e-9 * (1 + std::abs(want.mean_ulp)));
      EXPECT_EQ(mg.depth_mismatches, want.depth_mismatches);
      EXPECT_EQ(merged.pixels_differ, whole.pixels_differ);
      if (m == Mode::z) {
        EXPECT_GT(mg.depth_mismatches, 0);  // the 7.0 depths
      }
    }
  }
}

TEST(Metrics, ExactResultHasInfinitePsnrAndRowBandChecksRange) {
  Image img = filled(4, 3, ColorFormat::rgba32f, {0.5f, 0.25f, 0, 0.5f});
  const ReferenceImage ref = reference_composite(std::vector<ConstImageView>{img.view()},
                                                 Mode::over, {}, ColorFormat::rgba32f);
  ErrorSums s;
  s.add(img.view(), ref);
  EXPECT_TRUE(std::isinf(s.stats(ColorFormat::rgba32f).psnr));
  EXPECT_EQ(s.pixels_differ, 0);
  EXPECT_EQ(row_band(img.view(), 1, 3).desc().height, 2);
  EXPECT_EQ(row_band(img.view(), 1, 3).color(), img.view().color() + 4 * sizeof(Rgba32f));
  EXPECT_THROW(row_band(img.view(), 2, 4), Error);
}

// --- the bench's scenes, variants and plot ------------------------------------------------------

using apps::AccuracyScene;

TEST(AccuracyScenes, BandsEqualTheWholePartAndArePremultiplied) {
  for (AccuracyScene sc : {AccuracyScene::random, AccuracyScene::volume, AccuracyScene::mesh}) {
    const int P = 3;
    for (int r = 0; r < P; ++r) {
      const Image whole = apps::render_accuracy_part(sc, 7, r, P, 31, 19);
      const Image band = apps::render_accuracy_band(sc, 7, r, P, 31, 19, 5, 12);
      ASSERT_EQ(std::memcmp(band.view().color(), whole.view().color() + 5 * 31 * sizeof(Rgba32f),
                            band.desc().color_bytes()),
                0)
          << to_string(sc);
      std::int64_t thin = 0;
      for (std::int64_t i = 0; i < whole.desc().pixels(); ++i) {
        const Rgba32f p = whole.get(i);
        ASSERT_TRUE(p.a >= 0 && p.a <= 1 && p.r >= 0 && p.r <= p.a && p.g <= p.a && p.b <= p.a)
            << to_string(sc) << " pixel " << i;
        thin += p.a > 0 && p.a < 8.0f / 255.0f;
        if (sc == AccuracyScene::mesh) {
          ASSERT_TRUE(p.a == 0 || p.a == 1);
          ASSERT_EQ(p.a == 0, whole.depth(i) == kInf);
        }
      }
      // The volume's point: many pixels whose alpha is a few rgba8 units or less.
      if (sc == AccuracyScene::volume) {
        EXPECT_GT(thin, whole.desc().pixels() / 4);
      }
    }
  }
  EXPECT_EQ(apps::scene_mode(AccuracyScene::mesh), Mode::z);
  EXPECT_EQ(apps::parse_accuracy_scene("volume"), AccuracyScene::volume);
  EXPECT_THROW(apps::parse_accuracy_scene("teapot"), Error);
}

TEST(AccuracyVariants, ParseAndLabelRoundTrip) {
  for (const Mode m : {Mode::over, Mode::z})
    for (const apps::AccuracyVariant& v : apps::default_accuracy_variants(m))
      EXPECT_EQ(apps::parse_accuracy_variant(v.label()), v) << v.label();
  const apps::AccuracyVariant v =
      apps::parse_accuracy_variant("rgba32f/wire=rgba8/depth=u16/sparse");
  EXPECT_EQ(v.precision, ColorFormat::rgba32f);
  EXPECT_EQ(v.narrowest(), ColorFormat::rgba8);
  EXPECT_EQ(v.depth, DepthWire::u16);
  EXPECT_TRUE(v.sparse && v.z_only() && !v.opaque);
  EXPECT_FALSE(apps::parse_accuracy_variant("rgba16f/wire=rgba16f").wire.has_value());
  EXPECT_THROW(apps::parse_accuracy_variant("rgba8/wire=rgba32f"), Error);  // wider wire
  EXPECT_THROW(apps::parse_accuracy_variant("rgba8//sparse"), Error);
  EXPECT_THROW(apps::parse_accuracy_variant("rgba8/fast"), Error);
  EXPECT_THROW(apps::parse_accuracy_variant("rgba12"), Error);
}

TEST(AccuracyPlot, MarkersLegendAndText) {
  std::vector<apps::PlotPoint> pts = {{"random rgba8", 2.0, 1e-3, 0, 0},
                                      {"volume rgba32f", 4.0, 1e-7, 2, 1},
                                      {"mesh rgba32f", 1.0, 0.0, 2, 2}};
  const Image img = apps::draw_error_plot(pts, {"title", "time", "error", "a note"}, 640, 400);
  ASSERT_EQ(img.desc().width, 640);
  // Every palette colour used appears (markers and legend), and text was drawn in black.
  std::int64_t c0 = 0, c2 = 0, black = 0;
  const Rgba8 p0 = apps::plot_palette(0), p2 = apps::plot_palette(2);
  for (std::int64_t i = 0; i < img.desc().pixels(); ++i) {
    const Rgba8 p = img.view().pixels<Rgba8>()[i];
    c0 += p.r == p0.r && p.g == p0.g && p.b == p0.b;
    c2 += p.r == p2.r && p.g == p2.g && p.b == p2.b;
    black += p.r == 0 && p.g == 0 && p.b == 0;
    ASSERT_EQ(p.a, 255);
  }
  EXPECT_GT(c0, 2 * 60);  // two filled squares (plot and legend) of 9x9 pixels
  EXPECT_GT(c2, 60);
  EXPECT_GT(black, 500);
  // A glyph is drawn where asked: "1" at (0, 0) lights its stem column x = 2.
  Image t(ImageDesc{12, 8, ColorFormat::rgba8, false});
  const std::int64_t end = apps::draw_text(t.view(), 0, 0, "1", Rgba8{9, 9, 9, 255});
  EXPECT_EQ(end, 6);
  EXPECT_EQ(t.view().pixels<Rgba8>()[3 * 12 + 2].r, 9);
  EXPECT_EQ(t.view().pixels<Rgba8>()[3 * 12 + 0].r, 0);
  EXPECT_THROW(apps::draw_error_plot(pts, {}, 100, 100), Error);
}

}  // namespace
}  // namespace numacomp
