// Operators, conversions and the serial reference in one process (fast tier). The rgba8 rule is
// checked exhaustively against exact integer arithmetic; half and float `over` against double.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/half.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

constexpr float kInf = std::numeric_limits<float>::infinity();

std::uint32_t fbits(float v) {
  return std::bit_cast<std::uint32_t>(v);
}

// --- rgba8
// -------------------------------------------------------------------------------------------
TEST(Div255Round, EveryValueIsRoundToNearest) {
  static_assert(div255_round(0) == 0 && div255_round(65025) == 255);
  int bad = 0;
  for (std::uint32_t t = 0; t <= 65025; ++t) {
    // round(t / 255) = floor(t / 255 + 1/2) = floor((2t + 255) / 510); never a tie since
    // 2t = 255 (2n + 1) has no solution (even = odd).
    ASSERT_NE((2 * t) % 510, 255u);
    const std::uint32_t want = (2 * t + 255) / 510;
    if (div255_round(t) != want && ++bad <= 5)
      ADD_FAILURE() << "div255_round(" << t << ") = " << div255_round(t) << ", want " << want;
  }
  EXPECT_EQ(bad, 0);
}

// The documented rule of over8: out = f + round((255 - fa) * b / 255), rounded to nearest,
// saturated at 255. Checked for every (f, fa, b), with the rational done in integers.
TEST(Over8, ExhaustiveAgainstExactRational) {
  int bad = 0;
  std::int64_t saturated_valid = 0;
  double signed_error = 0;  // sum of (rounded - exact) in units of 1/255, over every (fa, b)
  for (int fa = 0; fa < 256; ++fa)
    for (int b = 0; b < 256; ++b) {
      const int t = (255 - fa) * b;
      int q = t / 255;
      const int rem = t % 255;
      ASSERT_NE(2 * rem, 255) << "a tie, which the rule says cannot happen";
      if (2 * rem > 255) ++q;
      signed_error += q - t / 255.0;
      for (int f = 0; f < 256; ++f) {
        const int want = std::min(255, f + q);
        const int got = over8(static_cast<std::uint8_t>(f), static_cast<std::uint8_t>(fa),
                              static_cast<std::uint8_t>(b));
        if (got != want && ++bad <= 5)
          ADD_FAILURE() << "over8(" << f << ", " << fa << ", " << b << ") = " << got << ", want "
                        << want;
        // Valid premultiplied front (f <= fa) never saturates: f + (1 - fa) b <= fa + 1 - fa.
        if (f <= fa && f + q > 255) ++saturated_valid;
      }
    }
  EXPECT_EQ(bad, 0);
  EXPECT_EQ(saturated_valid, 0);
  // Round to nearest has no truncation bias: the mean error over all pairs is ~0 (truncation
  // would give about -0.5 units).
  EXPECT_LT(std::fabs(signed_error / 65536.0), 0.01);
}

TEST(Over8, PixelUsesFrontAlphaForEveryChannel) {
  Rng rng(3);
  for (int i = 0; i < 20000; ++i) {
    const Rgba8 f{rng.byte(), rng.byte(), rng.byte(), rng.byte()};
    const Rgba8 b{rng.byte(), rng.byte(), rng.byte(), rng.byte()};
    const Rgba8 o = over(f, b);
    EXPECT_EQ(o.r, over8(f.r, f.a, b.r));
    EXPECT_EQ(o.g, over8(f.g, f.a, b.g));
    EXPECT_EQ(o.b, over8(f.b, f.a, b.b));
    ASSERT_EQ(o.a, over8(f.a, f.a, b.a));
  }
}

TEST(Over8, Identities) {
  for (int b = 0; b < 256; ++b) {
    const auto B = static_cast<std::uint8_t>(b);
    EXPECT_EQ(over8(0, 0, B), B) << "empty over b";
    for (int f = 0; f < 256; ++f) {
      const auto F = static_cast<std::uint8_t>(f);
      ASSERT_EQ(over8(F, 255, B), F) << "opaque f over b";
    }
  }
  for (int fa = 0; fa < 256; ++fa)
    for (int f = 0; f <= fa; ++f)
      ASSERT_EQ(over8(static_cast<std::uint8_t>(f), static_cast<std::uint8_t>(fa), 0), f)
          << "f over empty";
}

// --- float and half
// ---------------------------------------------------------------------------------
Rgba32f random_premultiplied(Rng& rng) {
  const auto a = static_cast<float>(rng.uniform());
  return {a * static_cast<float>(rng.uniform()), a * static_cast<float>(rng.uniform()),
          a * static_cast<float>(rng.uniform()), a};
}

double exact_over(double f, double fa, double b) {
  return f + (1.0 - fa) * b;
}

TEST(Over32f, EvaluatedAsWrittenAndWithinThreeRoundings) {
  Rng rng(11);
  const double rho = test::blend_rounding(ColorFormat::rgba32f);  // 3.01 * 2^-24, see test_util
  for (int i = 0; i < 200000; ++i) {
    const Rgba32f f = random_premultiplied(rng), b = random_premultiplied(rng);
    const Rgba32f o = over(f, b);
    const float fs[4] = {f.r, f.g, f.b, f.a}, bs[4] = {b.r, b.g, b.b, b.a},
                os[4] = {o.r, o.g, o.b, o.a};
    for (int c = 0; c < 4; ++c) {
      // The tests are built with -ffp-contract=off too, so this is the same two roundings.
      const float t = 1.0f - f.a;
      const float asw = fs[c] + t * bs[c];
      ASSERT_EQ(fbits(os[c]), fbits(asw)) << "channel " << c;
      ASSERT_LE(std::fabs(os[c] - exact_over(fs[c], f.a, bs[c])), rho) << "channel " << c;
    }
  }
}

TEST(Over32f, Identities) {
  Rng rng(12);
  const Rgba32f empty{0, 0, 0, 0};
  for (int i = 0; i < 10000; ++i) {
    const Rgba32f p = random_premultiplied(rng);
    Rgba32f opaque = random_premultiplied(rng);
    opaque.a = 1.0f;
    const Rgba32f a = over(empty, p), b = over(p, empty), c = over(opaque, p);
    ASSERT_EQ(std::memcmp(&a, &p, sizeof p), 0) << "empty over b";
    ASSERT_EQ(std::memcmp(&b, &p, sizeof p), 0) << "f over empty";
    ASSERT_EQ(std::memcmp(&c, &opaque, sizeof p), 0) << "opaque f over b";
  }
}

Rgba16f to_half(Rgba32f p) {
  return {float_to_half(p.r), float_to_half(p.g), float_to_half(p.b), float_to_half(p.a)};
}

TEST(Over16f, OneRoundingOfTheFloatBlend) {
  Rng rng(13);
  for (int i = 0; i < 200000; ++i) {
    // Half inputs: rounding is monotonic, so colour <= alpha survives the conversion.
    const Rgba16f f = to_half(random_premultiplied(rng)), b = to_half(random_premultiplied(rng));
    const Rgba16f o = over(f, b);
    const Rgba32f wide = over(
        Rgba32f{half_to_float(f.r), half_to_float(f.g), half_to_float(f.b), half_to_float(f.a)},
        Rgba32f{half_to_float(b.r), half_to_float(b.g), half_to_float(b.b), half_to_float(b.a)});
    const std::uint16_t fs[4] = {f.r, f.g, f.b, f.a}, bs[4] = {b.r, b.g, b.b, b.a},
                        os[4] = {o.r, o.g, o.b, o.a};
    const float ws[4] = {wide.r, wide.g, wide.b, wide.a};
    for (int c = 0; c < 4; ++c) {
      ASSERT_EQ(os[c], float_to_half(ws[c]))
          << "channel " << c << ": not one rounding of the float blend";
      // Within one rounding of half (2^-11 relative, 2^-25 absolute among subnormals) plus the
      // float blend's own error.
      const double exact =
          exact_over(half_to_float(fs[c]), half_to_float(f.a), half_to_float(bs[c]));
      const double err = std::fabs(half_to_float(os[c]) - exact);
      ASSERT_LE(err, std::ldexp(exact, -11) + 3.01 * std::ldexp(1.0, -24) + std::ldexp(1.0, -25))
          << "channel " << c << " exact " << exact << " got " << half_to_float(os[c]);
    }
  }
}

TEST(Over16f, Identities) {
  Rng rng(14);
  const Rgba16f empty{0, 0, 0, 0};
  for (int i = 0; i < 10000; ++i) {
    const Rgba16f p = to_half(random_premultiplied(rng));
    Rgba16f opaque = to_half(random_premultiplied(rng));
    opaque.a = float_to_half(1.0f);
    const Rgba16f a = over(empty, p), b = over(p, empty), c = over(opaque, p);
    ASSERT_EQ(std::memcmp(&a, &p, sizeof p), 0) << "empty over b";
    ASSERT_EQ(std::memcmp(&b, &p, sizeof p), 0) << "f over empty";
    ASSERT_EQ(std::memcmp(&c, &opaque, sizeof p), 0) << "opaque f over b";
  }
}

// --- range kernels
// ------------------------------------------------------------------------------------
using test::kFormats;

Image random_image(ColorFormat fmt, std::int64_t n, std::uint64_t seed, bool depth = true) {
  return test::make_image({n, 1, fmt, depth}, {test::Content::translucent, seed}, 0);
}

template <class P>
void expect_over_range_matches_scalar(const Image& f, const Image& b, const void* out,
                                      std::int64_t n) {
  for (std::int64_t i = 0; i < n; ++i) {
    const P want = over(f.view().pixels<P>()[i], b.view().pixels<P>()[i]);
    ASSERT_EQ(std::memcmp(&want, static_cast<const P*>(out) + i, sizeof(P)), 0) << "pixel " << i;
  }
}

TEST(BlendOver, MatchesScalarAndAllowsAliasing) {
  for (ColorFormat fmt : kFormats)
    for (std::int64_t n : {0, 1, 37}) {
      SCOPED_TRACE(std::string(to_string(fmt)) + " n=" + std::to_string(n));
      const Image f = random_image(fmt, n, 21), b = random_image(fmt, n, 22);
      Image out({n, 1, fmt, false});
      blend_over(fmt, f.view().color(), b.view().color(), out.view().color(), n);
      switch (fmt) {
        case ColorFormat::rgba8:
          expect_over_range_matches_scalar<Rgba8>(f, b, out.view().color(), n);
          break;
        case ColorFormat::rgba16f:
          expect_over_range_matches_scalar<Rgba16f>(f, b, out.view().color(), n);
          break;
        case ColorFormat::rgba32f:
          expect_over_range_matches_scalar<Rgba32f>(f, b, out.view().color(), n);
          break;
      }
      Image into_front = f, into_back = b;
      blend_over(fmt, into_front.view().color(), b.view().color(), into_front.view().color(), n);
      blend_over(fmt, f.view().color(), into_back.view().color(), into_back.view().color(), n);
      const std::size_t bytes = out.desc().color_bytes();
      // memcmp may not be given the null pointers of empty images, even for 0 bytes.
      if (bytes == 0) continue;
      EXPECT_EQ(std::memcmp(into_front.view().color(), out.view().color(), bytes), 0)
          << "out = front";
      EXPECT_EQ(std::memcmp(into_back.view().color(), out.view().color(), bytes), 0)
          << "out = back";
    }
}

// One pixel depth test: returns {front won (by colour bytes), output depth}.
struct ZResult {
  bool front;
  float z;
};
ZResult z1(ColorFormat fmt, float zf, float zb) {
  Image f({1, 1, fmt, true}), b({1, 1, fmt, true}), o({1, 1, fmt, true});
  f.set(0, {0.25f, 0.25f, 0.25f, 0.5f});
  b.set(0, {0.5f, 0.5f, 0.5f, 1.0f});
  blend_z(fmt, f.view().color(), &zf, b.view().color(), &zb, o.view().color(), o.view().depth(), 1);
  const std::size_t bpp = bytes_per_pixel(fmt);
  const bool front = std::memcmp(o.view().color(), f.view().color(), bpp) == 0;
  const bool back = std::memcmp(o.view().color(), b.view().color(), bpp) == 0;
  EXPECT_NE(front, back) << "output colour is neither input";
  return {front, o.view().depth()[0]};
}

TEST(BlendZ, TieAndSpecialDepths) {
  const float below = std::nextafter(0.5f, 0.0f), above = std::nextafter(0.5f, 1.0f);
  struct Case {
    float zf, zb;
    bool front;
    const char* what;
  };
  const Case cases[] = {
      {0.5f, 0.5f, true, "equal depth: front wins"},
      {above, 0.5f, false, "front one ulp farther: back wins"},
      {below, 0.5f, true, "front one ulp nearer: front wins"},
      {0.5f, above, true, "back one ulp farther"},
      {0.5f, below, false, "back one ulp nearer"},
      {kInf, kInf, true, "both empty: front (both empty)"},
      {kInf, 0.9f, false, "empty front loses"},
      {0.9f, kInf, true, "empty back loses"},
      {-kInf, 0.0f, true, "-inf is nearest"},
      {0.0f, -kInf, false, "-inf is nearest (back)"},
      {-kInf, -kInf, true, "both -inf: tie"},
      {-0.0f, 0.0f, true, "-0 == +0: tie, front"},
      {0.0f, -0.0f, true, "+0 == -0: tie, front"},
      {std::numeric_limits<float>::denorm_min(), 0.0f, false, "denormal farther than 0"},
  };
  for (ColorFormat fmt : kFormats)
    for (const Case& c : cases) {
      const ZResult r = z1(fmt, c.zf, c.zb);
      EXPECT_EQ(r.front, c.front) << to_string(fmt) << ": " << c.what;
      EXPECT_EQ(fbits(r.z), fbits(c.front ? c.zf : c.zb))
          << to_string(fmt) << ": " << c.what << ": depth bits of the winner";
    }
}

TEST(BlendZ, RangeAllowsAliasing) {
  for (ColorFormat fmt : kFormats) {
    SCOPED_TRACE(std::string(to_string(fmt)));
    const std::int64_t n = 53;
    const Image f = test::make_image({n, 1, fmt, true}, {test::Content::ties, 31}, 0);
    const Image b = test::make_image({n, 1, fmt, true}, {test::Content::ties, 31}, 1);
    Image out({n, 1, fmt, true});
    blend_z(fmt, f.view().color(), f.view().depth(), b.view().color(), b.view().depth(),
            out.view().color(), out.view().depth(), n);
    const std::size_t bpp = bytes_per_pixel(fmt);
    int ties = 0;
    for (std::int64_t i = 0; i < n; ++i) {
      const float zf = f.view().depth()[i], zb = b.view().depth()[i];
      const bool front = zf <= zb;
      ties += zf == zb;
      EXPECT_EQ(
          std::memcmp(out.view().color() + i * bpp, (front ? f : b).view().color() + i * bpp, bpp),
          0)
          << "pixel " << i;
      EXPECT_EQ(fbits(out.view().depth()[i]), fbits(front ? zf : zb)) << "pixel " << i;
    }
    EXPECT_GT(ties, 0) << "the ties generator should produce exact ties";
    Image into_front = f, into_back = b;
    blend_z(fmt, into_front.view().color(), into_front.view().depth(), b.view().color(),
            b.view().depth(), into_front.view().color(), into_front.view().depth(), n);
    blend_z(fmt, f.view().color(), f.view().depth(), into_back.view().color(),
            into_back.view().depth(), into_back.view().color(), into_back.view().depth(), n);
    EXPECT_TRUE(test::same_bytes(into_front, out, {0, n})) << "out = front";
    EXPECT_TRUE(test::same_bytes(into_back, out, {0, n})) << "out = back";
  }
}

// --- images and conversion
// ----------------------------------------------------------------------------
TEST(Image, NewAndClearedImagesAreEmpty) {
  for (ColorFormat fmt : kFormats) {
    Image img({5, 3, fmt, true});
    for (std::int64_t i = 0; i < 15; ++i) {
      const Rgba32f p = img.get(i);
      EXPECT_EQ(p.r, 0.0f);
      EXPECT_EQ(p.a, 0.0f);
      EXPECT_EQ(img.depth(i), kInf);
    }
    test::fill_bytes(img.view(), 0x5a);
    img.clear();
    for (std::int64_t i = 0; i < 15; ++i) {
      EXPECT_EQ(img.get(i).a, 0.0f);
      EXPECT_EQ(img.get(i).g, 0.0f);
      EXPECT_EQ(img.depth(i), kInf);
    }
  }
  EXPECT_EQ(Image({4, 4, ColorFormat::rgba8, false}).depth(3), kInf) << "no depth reads +inf";
}

TEST(Image, DescAndFormats) {
  EXPECT_EQ(bytes_per_pixel(ColorFormat::rgba8), 4u);
  EXPECT_EQ(bytes_per_pixel(ColorFormat::rgba16f), 8u);
  EXPECT_EQ(bytes_per_pixel(ColorFormat::rgba32f), 16u);
  for (ColorFormat fmt : kFormats) EXPECT_EQ(parse_color_format(to_string(fmt)), fmt);
  EXPECT_THROW(parse_color_format("rgb8"), Error);
  EXPECT_EQ(parse_mode("z"), Mode::z);
  EXPECT_EQ(parse_mode("over"), Mode::over);
  EXPECT_THROW(parse_mode("under"), Error);
  const ImageDesc d{509, 503, ColorFormat::rgba16f, true};
  EXPECT_EQ(d.pixels(), 509 * 503);
  EXPECT_EQ(d.color_bytes(), 509u * 503u * 8u);
  EXPECT_EQ(d.depth_bytes(), 509u * 503u * 4u);
}

TEST(LoadPixel, ExactWidening) {
  Image a({256, 1, ColorFormat::rgba8, false});
  for (int v = 0; v < 256; ++v) {
    const auto b = static_cast<std::uint8_t>(v);
    a.view().pixels<Rgba8>()[v] = {b, b, b, b};
  }
  for (int v = 0; v < 256; ++v) {
    const Rgba32f p = load_pixel(a, v);
    EXPECT_EQ(fbits(p.r), fbits(static_cast<float>(v) / 255.0f)) << v;
    EXPECT_EQ(fbits(p.a), fbits(static_cast<float>(v) / 255.0f)) << v;
  }
  Image h({4, 1, ColorFormat::rgba16f, false});
  const std::uint16_t bits[4] = {0x3c00, 0x0001, 0x3bff, 0x7bff};  // 1, min subnormal, <1, max
  for (int i = 0; i < 4; ++i) h.view().pixels<Rgba16f>()[i] = {bits[i], bits[i], bits[i], bits[i]};
  for (int i = 0; i < 4; ++i)
    EXPECT_EQ(fbits(load_pixel(h, i).g), fbits(half_to_float(bits[i]))) << i;
}

Image float_image(const std::vector<float>& values, bool depth) {
  Image img({static_cast<std::int64_t>(values.size()), 1, ColorFormat::rgba32f, depth});
  for (std::size_t i = 0; i < values.size(); ++i) {
    const float v = values[i];
    img.view().pixels<Rgba32f>()[i] = {v, v, v, v};
    if (depth) img.set_depth(static_cast<std::int64_t>(i), 0.125f * static_cast<float>(i));
  }
  return img;
}

TEST(Convert, ToRgba8RoundsToNearestAndClamps) {
  std::vector<float> v;
  std::vector<int> want;
  for (int k = 0; k < 256; ++k) {
    v.push_back(static_cast<float>(k) / 255.0f);
    want.push_back(k);
    v.push_back((k + 0.25f) / 255.0f);
    want.push_back(k);
    if (k < 255) {
      v.push_back((k + 0.75f) / 255.0f);
      want.push_back(k + 1);
    }
  }
  for (float x : {-0.5f, -kInf, -0.0f}) {
    v.push_back(x);
    want.push_back(0);
  }
  for (float x : {1.5f, kInf, 1.0001f}) {
    v.push_back(x);
    want.push_back(255);
  }
  const Image src = float_image(v, false);
  Image dst({src.desc().width, 1, ColorFormat::rgba8, false});
  convert(src, dst.view());
  for (std::size_t i = 0; i < v.size(); ++i) {
    const Rgba8 p = dst.view().pixels<Rgba8>()[i];
    EXPECT_EQ(p.r, want[i]) << "value " << v[i];
    EXPECT_EQ(p.a, want[i]) << "value " << v[i];
  }
}

TEST(Convert, ToHalfRoundsToNearestEven) {
  std::vector<float> v = {1.0f + std::ldexp(1.0f, -11),      // halfway: to even 1.0
                          1.0f + 3 * std::ldexp(1.0f, -11),  // halfway: to even 1 + 2^-9
                          1.0f + 1.01f * std::ldexp(1.0f, -11), 0.0f, 1.0f, 65504.0f,
                          std::ldexp(1.0f, -25) * 1.5f};  // subnormal half range
  const std::uint16_t fixed[3] = {0x3c00, 0x3c02, 0x3c01};
  Rng rng(41);
  for (int i = 0; i < 5000; ++i) v.push_back(static_cast<float>(rng.uniform() * 2.0));
  const Image src = float_image(v, false);
  Image dst({src.desc().width, 1, ColorFormat::rgba16f, false});
  convert(src, dst.view());
  for (std::size_t i = 0; i < v.size(); ++i) {
    const Rgba16f p = dst.view().pixels<Rgba16f>()[i];
    EXPECT_EQ(p.b, float_to_half(v[i])) << "value " << v[i];
    if (i < 3) {
      EXPECT_EQ(p.b, fixed[i]) << "value " << v[i];
    }
  }
}

TEST(Convert, WideningAndIdentity) {
  for (ColorFormat from : kFormats) {
    const Image src = random_image(from, 97, 51);
    Image same({97, 1, from, true});
    convert(src, same.view());
    EXPECT_TRUE(test::same_bytes(src, same, {0, 97})) << to_string(from) << " -> itself";
    Image wide({97, 1, ColorFormat::rgba32f, true});
    convert(src, wide.view());
    for (std::int64_t i = 0; i < 97; ++i) {
      const Rgba32f want = load_pixel(src, i), got = wide.get(i);
      ASSERT_EQ(std::memcmp(&want, &got, sizeof want), 0) << to_string(from) << " pixel " << i;
    }
  }
}

TEST(Convert, DepthHandlingAndRange) {
  const Image src = float_image({0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f}, true);
  {  // both have depth: copied
    Image dst({6, 1, ColorFormat::rgba16f, true});
    convert(src, dst.view());
    for (std::int64_t i = 0; i < 6; ++i) EXPECT_EQ(dst.depth(i), src.depth(i));
  }
  {  // only dst has depth: +inf
    const Image nodepth = float_image({0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f}, false);
    Image dst({6, 1, ColorFormat::rgba8, true});
    test::fill_bytes(dst.view(), 0);
    convert(nodepth, dst.view());
    for (std::int64_t i = 0; i < 6; ++i) EXPECT_EQ(dst.depth(i), kInf);
  }
  {  // only src has depth: colour converted, nothing else touched
    Image dst({6, 1, ColorFormat::rgba32f, false});
    convert(src, dst.view());
    EXPECT_TRUE(test::same_bytes(ConstImageView(dst.desc(), dst.view().color(), nullptr),
                                 ConstImageView(dst.desc(), src.view().color(), nullptr), {0, 6}));
  }
  {  // a sub-range: pixels outside it are not written
    Image dst({6, 1, ColorFormat::rgba32f, true});
    test::fill_bytes(dst.view(), 0xee);
    convert(src, dst.view(), 2, 5);
    EXPECT_TRUE(test::all_bytes(dst, {0, 2}, 0xee));
    EXPECT_TRUE(test::all_bytes(dst, {5, 6}, 0xee));
    EXPECT_TRUE(test::same_bytes(src, dst, {2, 5}));
  }
}

// --- the serial reference
// -----------------------------------------------------------------------------
Image one_pixel(Rgba32f c, float z, ColorFormat fmt = ColorFormat::rgba32f) {
  Image img({1, 1, fmt, true});
  img.set(0, c);
  img.set_depth(0, z);
  return img;
}

TEST(Reference, DepthTieGoesToTheEarlierPosition) {
  const Image a = one_pixel({0.1f, 0.2f, 0.3f, 0.5f}, 0.5f);
  const Image b = one_pixel({0.4f, 0.3f, 0.2f, 1.0f}, 0.5f);
  const std::vector<ConstImageView> in = {a, b};
  const ReferenceImage r01 = reference_composite(in, Mode::z, {0, 1}, ColorFormat::rgba32f);
  const ReferenceImage r10 = reference_composite(in, Mode::z, {1, 0}, ColorFormat::rgba32f);
  ASSERT_EQ(r01.color.size(), 1u);
  EXPECT_EQ(r01.color[0][0], static_cast<double>(0.1f));
  EXPECT_EQ(r10.color[0][0], static_cast<double>(0.4f));
  EXPECT_EQ(r01.depth.at(0), 0.5);
  const ReferenceImage rdef = reference_composite(in, Mode::z, {}, ColorFormat::rgba32f);
  EXPECT_EQ(rdef.color[0][0], static_cast<double>(0.1f)) << "empty order is rank order";
}

TEST(Reference, NanDepthIsEmpty) {
  const Image a = one_pixel({0, 0, 0, 0}, std::numeric_limits<float>::quiet_NaN());
  const Image b = one_pixel({0.4f, 0.3f, 0.2f, 1.0f}, 0.7f);
  const std::vector<ConstImageView> in = {a, b};
  const ReferenceImage r = reference_composite(in, Mode::z, {}, ColorFormat::rgba32f);
  EXPECT_EQ(r.color[0][3], 1.0);
  EXPECT_EQ(r.depth.at(0), static_cast<double>(0.7f));
  const ReferenceImage e =
      reference_composite(std::vector<ConstImageView>{a}, Mode::z, {}, ColorFormat::rgba32f);
  EXPECT_EQ(e.depth.at(0), std::numeric_limits<double>::infinity());
}

TEST(Reference, OverFrontToBackInDouble) {
  const Image a = one_pixel({0.1f, 0.2f, 0.3f, 0.5f}, 0.9f);
  const Image b = one_pixel({0.2f, 0.1f, 0.0f, 0.25f}, 0.1f);
  const Image c = one_pixel({0.6f, 0.6f, 0.6f, 1.0f}, 0.5f);
  const std::vector<ConstImageView> in = {a, b, c};
  const std::vector<int> order = {2, 0, 1};  // c is in front: opaque, hides everything
  EXPECT_EQ(reference_composite(in, Mode::over, order, ColorFormat::rgba32f).color[0][1],
            static_cast<double>(0.6f));
  const ReferenceImage r = reference_composite(in, Mode::over, {1, 0, 2}, ColorFormat::rgba32f);
  const double fa = 0.25f, fa2 = fa + (1 - fa) * 0.5;
  const double g = 0.1f + (1 - fa) * static_cast<double>(0.2f);
  EXPECT_DOUBLE_EQ(r.color[0][1], g + (1 - fa2) * static_cast<double>(0.6f));
  EXPECT_DOUBLE_EQ(r.color[0][3], fa2 + (1 - fa2) * 1.0);
}

TEST(Reference, QuantisesInputToThePrecision) {
  const Image a = one_pixel({0.31f, 0.2f, 0.0f, 0.5f}, 0.5f);
  const std::vector<ConstImageView> in = {a};
  const ReferenceImage r8 = reference_composite(in, Mode::over, {}, ColorFormat::rgba8);
  EXPECT_DOUBLE_EQ(r8.color[0][0] * 255.0, 79.0);   // 0.31 * 255 = 79.05
  EXPECT_DOUBLE_EQ(r8.color[0][3] * 255.0, 128.0);  // 127.5 + 0.5, floor
  const ReferenceImage r16 = reference_composite(in, Mode::over, {}, ColorFormat::rgba16f);
  EXPECT_EQ(r16.color[0][0], static_cast<double>(half_to_float(float_to_half(0.31f))));
}

TEST(Reference, CompareStats) {
  const Image a =
      test::make_image({13, 7, ColorFormat::rgba32f, false}, {test::Content::translucent, 61}, 0);
  const std::vector<ConstImageView> in = {a};
  const ReferenceImage r = reference_composite(in, Mode::over, {}, ColorFormat::rgba32f);
  const ErrorStats same = compare(a, r);
  EXPECT_EQ(same.max_abs, 0.0);
  EXPECT_EQ(same.rmse, 0.0);
  EXPECT_TRUE(std::isinf(same.psnr));
  Image b = a;
  b.view().pixels<Rgba32f>()[5].g += 0.25f;
  const ErrorStats off = compare(b, r);
  EXPECT_NEAR(off.max_abs, 0.25, 1e-6);
  EXPECT_NEAR(off.max_ulp, 0.25 * std::ldexp(1.0, 23), 1.0);
  EXPECT_GT(off.rmse, 0.0);
  EXPECT_EQ(unit_in_last_place(ColorFormat::rgba8), 1.0 / 255.0);
  EXPECT_EQ(unit_in_last_place(ColorFormat::rgba16f), std::ldexp(1.0, -10));
  EXPECT_EQ(unit_in_last_place(ColorFormat::rgba32f), std::ldexp(1.0, -23));
}

}  // namespace
}  // namespace numacomp
