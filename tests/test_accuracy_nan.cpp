// NaN and infinite colour or alpha in an input, under mpirun at P = 1, 2, 3, 4: the
// composite fails with a numacomp::Error on every rank, the same message naming the (lowest) bad
// rank and its count of bad pixels, and writes nothing; unless CompositeOptions::sanitize asks
// for a policy, which then gives the composite of the sanitised inputs (runtime/sanitize.hpp).
// Built only when CompositeOptions has the `sanitize` field (tests/accuracy.cmake).
#include <gtest/gtest.h>
#include <mpi.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "runtime/sanitize.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
const float kNaN = std::numeric_limits<float>::quiet_NaN();

using test::rank;
using test::ranks;
using test::world;

constexpr std::int64_t kW = 9, kH = 7;

std::vector<Image> clean_inputs(bool depth) {
  return test::make_images(ImageDesc{kW, kH, ColorFormat::rgba32f, depth}, ranks(), [](int r) {
    return test::ImageSpec{test::Content::translucent, 300 + static_cast<std::uint64_t>(r)};
  });
}

void poke(Image& img, std::int64_t i, int ch, float v) {
  img.view().pixels<float>()[4 * i + ch] = v;
}

// Runs one composite; returns the error message ("" when none) and whether the root's output
// still holds the sentinel bytes everywhere (nothing written).
struct Outcome {
  std::string error;
  bool untouched = true;
  Image output;
};
Outcome run(const CompositeOptions& o, const Image& input) {
  Compositor comp(world(), kW, kH, o);
  Outcome r;
  if (rank() == o.root) {
    r.output = Image(ImageDesc{kW, kH, o.precision, o.mode == Mode::z});
    test::fill_bytes(r.output.view(), 0xa5);
  }
  try {
    comp.composite(input, rank() == o.root ? r.output.view() : ImageView{});
  } catch (const Error& e) {
    r.error = e.what();
  }
  if (rank() == o.root) r.untouched = test::all_bytes(r.output.view(), {0, kW * kH}, 0xa5);
  return r;
}

void expect_same_everywhere(const std::string& msg, const std::string& what) {
  const auto all = test::allgather_strings(world(), msg);
  for (int r = 0; r < ranks(); ++r) EXPECT_EQ(all[r], all[0]) << what << ": rank " << r;
}

TEST(NonFinite, NanColourIsAnErrorOnEveryRank) {
  for (ColorFormat p : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f})
    for (Mode m : {Mode::over, Mode::z}) {
      std::vector<Image> in = clean_inputs(m == Mode::z);
      const int bad = ranks() - 1;
      poke(in[bad], 10, 0, kNaN);
      poke(in[bad], 11, 3, kNaN);
      poke(in[bad], 40, 3, kInf);
      CompositeOptions o;
      o.mode = m;
      o.precision = p;
      const Outcome r = run(o, in[static_cast<std::size_t>(rank())]);
      // rgba8 would silently turn NaN into 0: the check reads the input, whatever the precision.
      EXPECT_NE(r.error.find("rank " + std::to_string(bad) + ": "), std::string::npos) << r.error;
      EXPECT_NE(r.error.find("3 of 63 pixel(s)"), std::string::npos) << r.error;
      EXPECT_NE(r.error.find("2 NaN, 1 infinite"), std::string::npos) << r.error;
      EXPECT_NE(r.error.find("pixel 10 (x 1, y 1)"), std::string::npos) << r.error;
      EXPECT_TRUE(r.untouched) << "output written despite the error";
      expect_same_everywhere(r.error, to_string(p).data());
    }
}

TEST(NonFinite, SeveralBadRanksAndHalfOverflow) {
  std::vector<Image> in = clean_inputs(false);
  for (int r = 0; r < ranks(); ++r) poke(in[r], r, 1, r % 2 ? -kInf : 7e4f);
  CompositeOptions o;
  o.mode = Mode::over;
  o.precision = ColorFormat::rgba16f;  // 7e4 rounds to infinity in half: bad
  Outcome r = run(o, in[static_cast<std::size_t>(rank())]);
  EXPECT_NE(r.error.find("rank 0: "), std::string::npos) << r.error;
  EXPECT_NE(r.error.find("too large for rgba16f"), std::string::npos) << r.error;
  if (ranks() > 1) {
    EXPECT_NE(r.error.find("and " + std::to_string(ranks() - 1) + " other rank(s) failed"),
              std::string::npos)
        << r.error;
  }
  expect_same_everywhere(r.error, "several ranks");
  // In float 7e4 is an ordinary HDR value; only the odd ranks' -inf is bad.
  o.precision = ColorFormat::rgba32f;
  r = run(o, in[static_cast<std::size_t>(rank())]);
  if (ranks() == 1) {
    EXPECT_EQ(r.error, "");
  } else {
    EXPECT_NE(r.error.find("rank 1: "), std::string::npos) << r.error;
  }
}

// A float wire narrower than the working precision rounds each input first; a value is bad
// exactly where that rounding makes it infinite (65520 and above in half), whichever sparse or
// dense encoding and transport, and an rgba8 wire (which would turn NaN into 0) still reports NaN.
TEST(NonFinite, WireRoundingDecidesOverflow) {
  for (Encoding e : {Encoding::dense, Encoding::sparse})
    for (const char* t : {"mpi", "shm"}) {
      SCOPED_TRACE(std::string(to_string(e)) + " " + t);
      std::vector<Image> in = clean_inputs(false);
      poke(in[0], 5, 2, 65519.0f);  // rounds to 65504: an ordinary value
      CompositeOptions o;
      o.mode = Mode::over;
      o.precision = ColorFormat::rgba32f;
      o.wire_color = ColorFormat::rgba16f;
      o.encoding = e;
      o.transport = t;
      Outcome r = run(o, in[static_cast<std::size_t>(rank())]);
      EXPECT_EQ(r.error, "");
      const int bad = ranks() - 1;
      poke(in[bad], 8, 1, -65520.0f);  // rounds to -infinity
      r = run(o, in[static_cast<std::size_t>(rank())]);
      EXPECT_NE(r.error.find("rank " + std::to_string(bad) + ": "), std::string::npos) << r.error;
      EXPECT_NE(r.error.find("too large for rgba16f"), std::string::npos) << r.error;
      EXPECT_TRUE(r.untouched) << "output written despite the error";
      expect_same_everywhere(r.error, "wire rgba16f");
      poke(in[bad], 8, 1, 0.5f);
      poke(in[bad], 9, 3, kNaN);
      o.wire_color = ColorFormat::rgba8;
      r = run(o, in[static_cast<std::size_t>(rank())]);
      EXPECT_NE(r.error.find("1 NaN"), std::string::npos) << r.error;
      expect_same_everywhere(r.error, "wire rgba8");
    }
}

// Half input into an rgba8 wire (which would turn NaN and infinity into numbers): the conversion
// that reads the input reports them, in every working precision, encoding and transport.
TEST(NonFinite, HalfInputIntoAnRgba8Wire) {
  for (ColorFormat p : {ColorFormat::rgba16f, ColorFormat::rgba32f})
    for (Encoding e : {Encoding::dense, Encoding::sparse})
      for (const char* t : {"mpi", "shm"}) {
        SCOPED_TRACE(std::string(to_string(p)) + " " + std::string(to_string(e)) + " " + t);
        std::vector<Image> in = clean_inputs(false);
        const int bad = ranks() - 1;
        poke(in[bad], 12, 0, kNaN);
        poke(in[bad], 50, 3, -kInf);
        Image half(ImageDesc{kW, kH, ColorFormat::rgba16f, false});
        convert(in[static_cast<std::size_t>(rank())], half.view());
        CompositeOptions o;
        o.mode = Mode::over;
        o.precision = p;
        o.wire_color = ColorFormat::rgba8;
        o.encoding = e;
        o.transport = t;
        const Outcome r = run(o, half);
        EXPECT_NE(r.error.find("rank " + std::to_string(bad) + ": "), std::string::npos) << r.error;
        EXPECT_NE(r.error.find("1 NaN, 1 infinite"), std::string::npos) << r.error;
        EXPECT_NE(r.error.find("pixel 12 (x 3, y 1)"), std::string::npos) << r.error;
        EXPECT_TRUE(r.untouched) << "output written despite the error";
        expect_same_everywhere(r.error, "half into rgba8");
      }
}

TEST(NonFinite, CompositorStaysUsableAfterTheError) {
  std::vector<Image> in = clean_inputs(true);
  Image bad = in[static_cast<std::size_t>(rank())];
  poke(bad, 0, 2, kNaN);
  CompositeOptions o;  // z, rgba32f
  Compositor comp(world(), kW, kH, o);
  Image out(ImageDesc{kW, kH, ColorFormat::rgba32f, true});
  const ImageView ov = rank() == 0 ? out.view() : ImageView{};
  std::string msg;
  try {
    comp.composite(bad, ov);
  } catch (const Error& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("NaN"), std::string::npos);
  comp.composite(in[static_cast<std::size_t>(rank())], ov);
  if (rank() == 0) {
    const ReferenceImage ref =
        reference_composite(test::views(in), Mode::z, {}, ColorFormat::rgba32f);
    EXPECT_TRUE(test::matches_reference(out.view(), ref, {0, kW * kH}, Mode::z,
                                        ColorFormat::rgba32f, ranks()));
  }
}

TEST(NonFinite, SanitiseOnRequest) {
  for (Sanitize policy : {Sanitize::zero, Sanitize::empty})
    for (ColorFormat p : {ColorFormat::rgba16f, ColorFormat::rgba32f}) {
      std::vector<Image> in = clean_inputs(true);
      for (int r = 0; r < ranks(); ++r) {
        poke(in[r], 3 + r, 0, kNaN);
        poke(in[r], 20, 3, kInf);
        poke(in[r], 30, 1, -kNaN);
      }
      // The expected result: the composite of the inputs sanitised by the same policy.
      std::vector<Image> clean = in;
      for (Image& img : clean) sanitize(img.view(), p, policy);
      const Image before = in[static_cast<std::size_t>(rank())];
      CompositeOptions o;
      o.mode = Mode::over;
      o.precision = p;
      o.sanitize = policy;
      const Outcome r = run(o, in[static_cast<std::size_t>(rank())]);
      EXPECT_EQ(r.error, "") << to_string(policy);
      // The caller's input is never modified.
      EXPECT_TRUE(test::same_bytes(before.view(), in[static_cast<std::size_t>(rank())].view(),
                                   {0, kW * kH}));
      if (rank() != 0) continue;
      const ReferenceImage ref = reference_composite(test::views(clean), Mode::over, {}, p);
      for (std::int64_t i = 0; i < kW * kH; ++i) {
        for (int c = 0; c < 4; ++c)
          EXPECT_NEAR(test::channel(r.output.view(), i, c), ref.color[i][c],
                      test::over_tolerance(ranks(), p))
              << to_string(policy) << " " << to_string(p) << " pixel " << i << " channel " << c;
        for (int c = 0; c < 4; ++c)
          EXPECT_FALSE(std::isnan(test::channel(r.output.view(), i, c))) << "pixel " << i;
      }
    }
}

}  // namespace
}  // namespace numacomp
