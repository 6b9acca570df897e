// One-process tests of the active-pixel encoding (collectives/sparse.hpp): every encoded piece
// blends to exactly what its dense form blends to, never exceeds the stated size bound (dense plus
// a 32-byte header, worst case alternating active and inactive pixels), and skipping empty pixels
// is exact in every format; wire formats, opaque colour, depth quantisation, row spans and row
// interleaving.
#include <gtest/gtest.h>

#include <Imath/half.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <vector>

#include "collectives/sparse.hpp"
#include "runtime/error.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

using test::kFormats;

// Which pixels of a test image are active.
enum class Pattern { none, all, alternating, random, spans };
const Pattern kPatterns[] = {Pattern::none, Pattern::all, Pattern::alternating, Pattern::random,
                             Pattern::spans};

bool active_at(Pattern p, std::int64_t i, std::uint64_t seed) {
  switch (p) {
    case Pattern::none:
      return false;
    case Pattern::all:
      return true;
    case Pattern::alternating:
      return i % 2 == 1;
    case Pattern::random:
      return test::hash_of(seed, 7, static_cast<std::uint64_t>(i)) % 3 == 0;
    case Pattern::spans:  // long runs and long gaps, some longer than a 16-bit run word
      return (i / 70001 + i / 101) % 3 == 0;
  }
  return false;
}

// memcmp that may be given the null pointers of empty vectors (memcmp itself may not, even for 0
// bytes).
bool same_bytes(const void* a, const void* b, std::size_t n) {
  return n == 0 || std::memcmp(a, b, n) == 0;
}

// A working image (planes owned by vectors) with the given pattern of active pixels, already in
// canonical form, as load_pixels leaves it.
struct Work {
  WireFormat w;
  std::int64_t width = 0, height = 0;
  std::vector<std::byte> color;
  std::vector<float> depth;
  std::vector<std::byte> wire_color, wire_depth;  // a narrower wire format's planes
  Planes planes() {
    Planes p{w.has_color ? color.data() : nullptr, w.has_depth ? depth.data() : nullptr};
    if (w.identity()) return p;
    const auto n = static_cast<std::size_t>(width * height);
    if (w.has_color) {
      wire_color.resize(n * bytes_per_pixel(w.color));
      p.wire_color = wire_color.data();
    }
    if (w.has_depth) {
      wire_depth.resize(n * w.depth_bytes());
      p.wire_depth = wire_depth.data();
    }
    return p;
  }
};

// The input image of make_work: n pixels in a row, rgba32f with depth.
Image make_source(const WireFormat& w, std::int64_t n, Pattern p, std::uint64_t seed) {
  Image src(ImageDesc{n, 1, ColorFormat::rgba32f, true});
  for (std::int64_t i = 0; i < n; ++i) {
    if (!active_at(p, i, seed)) continue;
    Rng rng(test::hash_of(seed, 1, static_cast<std::uint64_t>(i)));
    const float a = w.alpha ? static_cast<float>(rng.uniform()) : 1.0f;
    const float c[3] = {a * static_cast<float>(rng.uniform()),
                        a * static_cast<float>(rng.uniform()),
                        a * static_cast<float>(rng.uniform())};
    // Over mode needs some channel non-zero to count as active.
    src.set(i, {c[0], c[1], std::max(c[2], 0.5f), std::max(a, 0.5f)});
    src.set_depth(i, static_cast<float>(rng.uniform()));
  }
  return src;
}

// Empty working planes for n pixels.
Work empty_work(const WireFormat& w, std::int64_t width, std::int64_t height) {
  Work k;
  k.w = w;
  k.width = width;
  k.height = height;
  const std::int64_t n = width * height;
  k.color.resize(w.has_color ? static_cast<std::size_t>(n) * bytes_per_pixel(w.work) : 0);
  k.depth.resize(w.has_depth ? static_cast<std::size_t>(n) : 0);
  return k;
}

Work make_work(const WireFormat& w, std::int64_t width, std::int64_t height, Pattern p,
               std::uint64_t seed) {
  Work k;
  k.w = w;
  k.width = width;
  k.height = height;
  const std::int64_t n = width * height;
  const ImageDesc d{n, 1, w.work, w.has_depth};
  const Image src = make_source(w, n, p, seed);
  k.color.resize(w.has_color ? d.color_bytes() : 0);
  k.depth.resize(w.has_depth ? static_cast<std::size_t>(n) : 0);
  const DepthCodec codec{w.depth, 0.0, 1.0};
  load_pixels(w, codec, !w.alpha, src, 0, k.planes(), 0, n);
  return k;
}

ValidMask all_valid(std::int64_t width, std::int64_t height) {
  ValidMask s;
  s.reset(width * height);
  s.set(0, width * height);
  return s;
}

std::vector<WireFormat> wire_formats() {
  std::vector<WireFormat> out;
  for (Mode m : {Mode::z, Mode::over, Mode::depth})
    for (ColorFormat work : kFormats)
      for (ColorFormat color : kFormats) {
        if (bytes_per_pixel(color) > bytes_per_pixel(work)) continue;
        for (bool alpha : {true, false})
          for (DepthWire dw : {DepthWire::f32, DepthWire::u16, DepthWire::u24}) {
            if (m != Mode::z && !alpha) continue;
            if (m == Mode::over && dw != DepthWire::f32) continue;
            if (m == Mode::depth && (color != work || work != ColorFormat::rgba32f)) continue;
            out.push_back(WireFormat::of(m, work, color, alpha, dw));
          }
      }
  return out;
}

std::string label(const WireFormat& w) {
  return std::string(to_string(w.mode)) + " work " + std::string(to_string(w.work)) + " wire " +
         std::string(to_string(w.color)) + (w.alpha ? "" : " rgb") + " depth " +
         std::string(to_string(w.depth));
}

// Every wire format, activity pattern and blend side, each under its own trace, with seeds counted
// up from first_seed: f(w, p, front, seed).
template <class F>
void for_each_piece_case(std::uint64_t first_seed, F&& f) {
  std::uint64_t seed = first_seed;
  for (const WireFormat& w : wire_formats())
    for (Pattern p : kPatterns)
      for (bool front : {true, false}) {
        SCOPED_TRACE(label(w) + " pattern " + std::to_string(static_cast<int>(p)) +
                     (front ? " front" : " back"));
        f(w, p, front, seed++);
      }
}

// The piece as the dense wire form would carry it: encode a copy densely.
TEST(SparseCodec, EncodedPiecesBlendLikeDenseOnesAndObeyTheBound) {
  const std::int64_t width = 97, height = 5;  // pieces cross row boundaries
  for_each_piece_case(11, [&](const WireFormat& w, Pattern p, bool front, std::uint64_t seed) {
    const Range r{13, width * height - 21};
    Work sender_s = make_work(w, width, height, p, seed);
    Work sender_d = sender_s;
    Work acc_s = make_work(w, width, height, Pattern::random, seed + 1000);
    Work acc_d = acc_s;
    ValidMask vs = all_valid(width, height), vd = all_valid(width, height);
    ValidMask as = all_valid(width, height), ad = all_valid(width, height);
    std::vector<RunWord> runs(static_cast<std::size_t>(width * height));
    const PieceHeader hs =
        encode_piece(w, sender_s.planes(), vs, r, runs.data() + r.begin, Encoding::sparse);
    const PieceHeader hd = encode_piece(w, sender_d.planes(), vd, r, nullptr, Encoding::dense);
    EXPECT_EQ(hd.dense, 1u);
    EXPECT_EQ(hd.payload_bytes(w), static_cast<std::size_t>(r.size()) * w.pixel_bytes());
    // The bound: never more than dense plus the header.
    EXPECT_LE(hs.payload_bytes(w) + sizeof(PieceHeader), encoded_bound(w, r.size()));
    if (p == Pattern::none) {
      EXPECT_EQ(hs.payload_bytes(w), 0u);
    }
    if (p == Pattern::all) {
      EXPECT_EQ(hs.dense, 1u);
    }
    if (p == Pattern::spans) {
      EXPECT_EQ(hs.dense, 0u);
    }
    const PieceView v_s = piece_at(w, hs, sender_s.planes(), r, runs.data() + r.begin);
    const PieceView v_d = piece_at(w, hd, sender_d.planes(), r, nullptr);
    blend_piece(w, v_s, acc_s.planes(), as, r, front);
    blend_piece(w, v_d, acc_d.planes(), ad, r, front);
    EXPECT_TRUE(acc_s.color == acc_d.color) << "colour differs";
    EXPECT_TRUE(same_bytes(acc_s.depth.data(), acc_d.depth.data(), acc_s.depth.size() * 4))
        << "depth differs";
  });
}

// A piece read in place by a memory peer: in the working format (identity) the encoder writes the
// run words only and leaves every pixel where it lies; the reader blends and decodes the runs from
// their own positions, with the same header and the same bits as the compacted piece. Narrower
// wire formats still compact (in_place changes nothing for them).
TEST(SparseCodec, PiecesReadInPlaceBlendAndDecodeLikeCompactedOnes) {
  const std::int64_t width = 97, height = 5;
  for_each_piece_case(5011, [&](const WireFormat& w, Pattern p, bool front, std::uint64_t seed) {
    const Range r{13, width * height - 21};
    Work sender_c = make_work(w, width, height, p, seed);
    Work sender_p = sender_c;
    const Work original = sender_c;
    Work acc_c = make_work(w, width, height, Pattern::random, seed + 1000);
    Work acc_p = acc_c;
    ValidMask vc = all_valid(width, height), vp = all_valid(width, height);
    ValidMask ac = all_valid(width, height), ap = all_valid(width, height);
    std::vector<RunWord> runs_c(static_cast<std::size_t>(width * height));
    std::vector<RunWord> runs_p(runs_c.size());
    const PieceHeader hc =
        encode_piece(w, sender_c.planes(), vc, r, runs_c.data() + r.begin, Encoding::sparse);
    const PieceHeader hp =
        encode_piece(w, sender_p.planes(), vp, r, runs_p.data() + r.begin, Encoding::sparse, true);
    EXPECT_EQ(std::memcmp(&hc, &hp, sizeof hc), 0) << "headers differ";
    EXPECT_TRUE(same_bytes(runs_c.data(), runs_p.data(), hc.run_bytes()));
    if (w.identity() && !hp.dense) {
      EXPECT_TRUE(sender_p.color == original.color) << "colour moved";
      EXPECT_TRUE(
          same_bytes(sender_p.depth.data(), original.depth.data(), original.depth.size() * 4))
          << "depth moved";
    }
    const PieceView v_c = piece_at(w, hc, sender_c.planes(), r, runs_c.data() + r.begin);
    const PieceView v_p = piece_at(w, hp, sender_p.planes(), r, runs_p.data() + r.begin, true);
    EXPECT_EQ(v_p.in_place, w.identity());
    blend_piece(w, v_c, acc_c.planes(), ac, r, front);
    blend_piece(w, v_p, acc_p.planes(), ap, r, front);
    EXPECT_TRUE(acc_c.color == acc_p.color) << "colour differs";
    EXPECT_TRUE(same_bytes(acc_c.depth.data(), acc_p.depth.data(), acc_c.depth.size() * 4))
        << "depth differs";
    const ImageDesc od{width, height, ColorFormat::rgba32f, true};
    Image out_c(od), out_p(od);
    test::fill_bytes(out_c.view(), 0x5a);
    test::fill_bytes(out_p.view(), 0x5a);
    const DepthCodec codec{w.depth, 0.0, 1.0};
    decode_piece(w, codec, v_c, r, out_c.view(), {}, w.has_depth);
    decode_piece(w, codec, v_p, r, out_p.view(), {}, w.has_depth);
    EXPECT_TRUE(test::same_bytes(out_c, out_p, {0, width * height})) << "decoded differ";
  });
}

// The worst case for runs: every other pixel active, one run word per active pixel. The encoder
// sends runs (n/2 words and n/2 pixels) only where sparse_pays says they are cheaper than dense,
// work per run included (for noise like this, never once a piece has a few runs), so the bytes
// never exceed dense + header whatever the pixel size.
TEST(SparseCodec, AlternatingIsTheWorstCaseAndStaysWithinTheBound) {
  for (const WireFormat& w : wire_formats()) {
    SCOPED_TRACE(label(w));
    for (std::int64_t n : {1, 2, 3, 64, 1000, 70000}) {
      Work s = make_work(w, n, 1, Pattern::alternating, 5);
      ValidMask v = all_valid(n, 1);
      std::vector<RunWord> runs(static_cast<std::size_t>(n));
      const PieceHeader h = encode_piece(w, s.planes(), v, {0, n}, runs.data(), Encoding::sparse);
      EXPECT_LE(h.payload_bytes(w) + sizeof(PieceHeader), encoded_bound(w, n));
      const std::size_t as_runs =
          static_cast<std::size_t>(n / 2) * (sizeof(RunWord) + w.pixel_bytes());
      const std::size_t dense = static_cast<std::size_t>(n) * w.pixel_bytes();
      const auto half = static_cast<std::uint64_t>(n / 2);
      const bool sparse = sparse_pays(half, half, static_cast<std::uint64_t>(n), w.pixel_bytes());
      EXPECT_EQ(h.payload_bytes(w), sparse ? as_runs : dense) << "n " << n;
      EXPECT_EQ(h.dense, sparse ? 0u : 1u) << "n " << n;
      if (n >= 64) {
        EXPECT_EQ(h.dense, 1u) << "noise must travel dense, n " << n;
      }
    }
  }
}

// The per-run charge: one long run of active pixels in a piece goes sparse however short the
// gaps around it, and a piece of short runs goes dense even when most pixels are background.
TEST(SparseCodec, LongRunsGoSparseNoiseGoesDense) {
  EXPECT_TRUE(sparse_pays(1, 500, 1000, 8));
  EXPECT_TRUE(sparse_pays(10, 1000, 4096, 8));
  EXPECT_FALSE(sparse_pays(100, 200, 4096, 8));  // runs of 2 pixels: noise
  EXPECT_FALSE(sparse_pays(1, 1000, 1000, 8));   // everything active: dense is smaller
  EXPECT_TRUE(sparse_pays(0, 0, 1, 4));          // nothing active: the header alone
}

// At 100% active a piece costs exactly dense plus the header (one run would cost 4 bytes more).
TEST(SparseCodec, FullyActiveCostsTheHeaderOnly) {
  for (const WireFormat& w : wire_formats()) {
    const std::int64_t n = 4099;
    Work s = make_work(w, n, 1, Pattern::all, 9);
    ValidMask v = all_valid(n, 1);
    std::vector<RunWord> runs(static_cast<std::size_t>(n));
    const PieceHeader h = encode_piece(w, s.planes(), v, {0, n}, runs.data(), Encoding::sparse);
    EXPECT_EQ(h.dense, 1u) << label(w);
    EXPECT_EQ(h.payload_bytes(w), static_cast<std::size_t>(n) * w.pixel_bytes()) << label(w);
  }
}

// Long gaps and runs split into 16-bit words and decode back to the same pixels.
TEST(SparseCodec, LongRunsAndGapsSplitIntoWords) {
  WireFormat w;
  w.mode = Mode::z;
  w.work = w.color = ColorFormat::rgba8;
  const std::int64_t n = 3 * kMaxRun + 17;
  Work s = make_work(w, n, 1, Pattern::none, 1);
  // Active: [10, 10 + 2 kMaxRun + 5) and the last pixel.
  Work a = make_work(w, n, 1, Pattern::all, 2);
  for (std::int64_t i = 10; i < 10 + 2 * kMaxRun + 5; ++i) {
    std::memcpy(s.color.data() + i * 4, a.color.data() + i * 4, 4);
    s.depth[i] = a.depth[i];
  }
  s.depth[n - 1] = 0.5f;
  std::memcpy(s.color.data() + (n - 1) * 4, a.color.data(), 4);
  Work orig = s;
  ValidMask v = all_valid(n, 1);
  std::vector<RunWord> runs(static_cast<std::size_t>(n));
  const PieceHeader h = encode_piece(w, s.planes(), v, {0, n}, runs.data(), Encoding::sparse);
  ASSERT_EQ(h.dense, 0u);
  EXPECT_EQ(h.active, static_cast<std::uint64_t>(2 * kMaxRun + 6));
  // Words: (10, 65535), (0, 65535), (0, 5), then a gap of kMaxRun + 11 - 1: (65535, 0), (?, 1).
  ASSERT_EQ(h.runs, 5u);
  EXPECT_EQ(runs[0].skip, 10);
  EXPECT_EQ(runs[0].count, kMaxRun);
  EXPECT_EQ(runs[1].skip, 0);
  EXPECT_EQ(runs[2].count, 5);
  EXPECT_EQ(runs[3].skip, kMaxRun);
  EXPECT_EQ(runs[3].count, 0);
  EXPECT_EQ(runs[4].count, 1);
  // Decoding gives the original image back.
  Image out(ImageDesc{n, 1, ColorFormat::rgba8, true});
  test::fill_bytes(out.view(), 0x5a);
  decode_piece(w, DepthCodec{}, piece_at(w, h, s.planes(), {0, n}, runs.data()), {0, n}, out.view(),
               {}, true);
  EXPECT_TRUE(same_bytes(out.view().color(), orig.color.data(), orig.color.size()));
  EXPECT_TRUE(same_bytes(out.view().depth(), orig.depth.data(), orig.depth.size() * 4));
}

// Skipping is exact: x over empty == x and empty over x == x bit for bit, and the depth test
// against an empty pixel returns x, in every format. rgba8: every channel value and alpha
// exhaustively; half: every finite non-negative bit pattern; float: random and special values.
TEST(SparseCodec, SkippingEmptyPixelsIsExact) {
  for (std::uint32_t a = 0; a < 256; ++a)
    for (std::uint32_t c = 0; c < 256; ++c) {
      const auto v = static_cast<std::uint8_t>(c), al = static_cast<std::uint8_t>(a);
      ASSERT_EQ(over8(v, al, 0), v);  // x over empty
      ASSERT_EQ(over8(0, 0, v), v);   // empty over x
    }
  const Rgba16f e16{0, 0, 0, 0};
  for (std::uint32_t bits = 0; bits < 0x7c00; ++bits) {  // +0 .. largest finite half
    const auto b = static_cast<std::uint16_t>(bits);
    const Rgba16f x{b, b, b, static_cast<std::uint16_t>(0x3c00 - (bits % 0x3c00))};
    const Rgba16f xo = over(x, e16), ox = over(e16, x);
    ASSERT_EQ(std::memcmp(&xo, &x, sizeof x), 0) << bits;
    ASSERT_EQ(std::memcmp(&ox, &x, sizeof x), 0) << bits;
  }
  Rng rng(77);
  const Rgba32f e32{0, 0, 0, 0};
  std::vector<float> values = {
      0.0f, 1.0f, std::numeric_limits<float>::denorm_min(), std::numeric_limits<float>::min(), 0.5f,
      2.0f, 1e30f};
  for (int i = 0; i < 100000; ++i) values.push_back(static_cast<float>(rng.uniform()));
  for (std::size_t i = 0; i < values.size(); ++i) {
    const float a = values[(i * 7919) % values.size()];
    const Rgba32f x{values[i], values[(i + 1) % values.size()], values[(i + 2) % values.size()], a};
    const Rgba32f xo = over(x, e32), ox = over(e32, x);
    ASSERT_EQ(std::memcmp(&xo, &x, sizeof x), 0) << i;
    ASSERT_EQ(std::memcmp(&ox, &x, sizeof x), 0) << i;
  }
}

// load_pixels canonicalises: -0 colour becomes +0 (so an all-zero pixel is inactive and skipping
// it exact), a z-mode pixel at +infinity or NaN depth loses its colour, NaN depth becomes +inf.
TEST(SparseCodec, LoadCanonicalisesEmptyPixels) {
  WireFormat w;
  w.mode = Mode::over;
  w.work = w.color = ColorFormat::rgba32f;
  w.has_depth = false;
  Image src(ImageDesc{3, 1, ColorFormat::rgba32f, false});
  src.set(0, {-0.0f, -0.0f, -0.0f, -0.0f});
  src.set(1, {-0.0f, 0.25f, 0.0f, 0.5f});
  std::vector<std::byte> c(3 * 16);
  EXPECT_EQ(load_pixels(w, {}, false, src, 0, Planes{c.data(), nullptr}, 0, 3), 1);
  float f[12];
  std::memcpy(f, c.data(), sizeof f);
  EXPECT_EQ(std::bit_cast<std::uint32_t>(f[0]), 0u);
  EXPECT_EQ(std::bit_cast<std::uint32_t>(f[4]), 0u);
  EXPECT_EQ(f[5], 0.25f);

  w.mode = Mode::z;
  w.has_depth = true;
  Image zs(ImageDesc{3, 1, ColorFormat::rgba32f, true});
  zs.set(0, {0.5f, 0.5f, 0.5f, 1.0f});
  zs.set_depth(0, kEmptyDepth);
  zs.set(1, {0.5f, 0.5f, 0.5f, 1.0f});
  zs.set_depth(1, std::numeric_limits<float>::quiet_NaN());
  zs.set(2, {0.5f, 0.5f, 0.5f, 1.0f});
  zs.set_depth(2, 0.25f);
  std::vector<float> z(3);
  EXPECT_EQ(load_pixels(w, {}, false, zs, 0, Planes{c.data(), z.data()}, 0, 3), 1);
  std::memcpy(f, c.data(), sizeof f);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(f[i], 0.0f);
  EXPECT_EQ(z[0], kEmptyDepth);
  EXPECT_EQ(z[1], kEmptyDepth);
  EXPECT_EQ(z[2], 0.25f);
}

TEST(SparseCodec, OpaqueAndDepthRangePromisesAreChecked) {
  WireFormat w;
  w.mode = Mode::z;
  w.work = w.color = ColorFormat::rgba8;
  w.alpha = false;
  Image src(ImageDesc{2, 1, ColorFormat::rgba32f, true});
  src.set(0, {0.5f, 0.5f, 0.5f, 1.0f});
  src.set_depth(0, 0.5f);
  src.set(1, {0.25f, 0.25f, 0.25f, 0.5f});
  src.set_depth(1, 0.5f);
  std::vector<std::byte> c(8);
  std::vector<float> z(2);
  EXPECT_THROW(load_pixels(w, {}, true, src, 0, Planes{c.data(), z.data()}, 0, 2), Error);
  EXPECT_EQ(load_pixels(w, {}, true, src, 0, Planes{c.data(), z.data()}, 0, 1), 1);
  src.set_depth(1, kEmptyDepth);  // an empty pixel may have any alpha: it is no fragment
  EXPECT_EQ(load_pixels(w, {}, true, src, 0, Planes{c.data(), z.data()}, 0, 2), 1);

  w.alpha = true;
  w.depth = DepthWire::u16;
  const DepthCodec codec{DepthWire::u16, 0.25, 0.75};
  src.set_depth(1, 0.8f);
  EXPECT_THROW(load_pixels(w, codec, false, src, 0, Planes{c.data(), z.data()}, 0, 2), Error);
  src.set_depth(1, 0.75f);
  EXPECT_EQ(load_pixels(w, codec, false, src, 0, Planes{c.data(), z.data()}, 0, 2), 2);
  EXPECT_EQ(z[0], static_cast<float>(codec.steps() / 2));
  EXPECT_EQ(z[1], static_cast<float>(codec.steps()));
}

// The quantisation rule: monotonic, the top code is empty, and depths at least a step apart
// (with a margin for the double arithmetic, 1e-8 of a step; 1e-7 here) never share a code.
TEST(SparseCodec, DepthQuantisationKeepsWinnersOfSeparatedFragments) {
  for (DepthWire dw : {DepthWire::u16, DepthWire::u24})
    for (auto [near, far] :
         {std::pair{0.0, 1.0}, std::pair{-3.5, 250.0}, std::pair{0.125, 0.126}}) {
      const DepthCodec c{dw, near, far};
      SCOPED_TRACE(std::string(to_string(dw)) + " [" + std::to_string(near) + ", " +
                   std::to_string(far) + "]");
      EXPECT_EQ(c.encode(static_cast<float>(near)), 0.0f);
      EXPECT_EQ(c.decode(0.0f), static_cast<float>(near));
      EXPECT_EQ(c.encode(kEmptyDepth), kEmptyDepth);
      EXPECT_EQ(c.decode(kEmptyDepth), kEmptyDepth);
      EXPECT_EQ(c.steps() + 1, static_cast<double>(c.empty_code()));
      Rng rng(5);
      float prev_z = static_cast<float>(near);
      float prev_c = c.encode(prev_z);
      for (int i = 0; i < 200000; ++i) {
        // Monotonic along an increasing sweep of floats through the range.
        const float z = std::nextafter(prev_z, std::numeric_limits<float>::infinity()) +
                        static_cast<float>(rng.uniform() * c.step() * 3);
        if (z >= far) break;
        const float code = c.encode(z);
        ASSERT_GE(code, prev_c);
        ASSERT_LE(code, static_cast<float>(c.steps()));
        ASSERT_EQ(code, std::floor(code));
        prev_z = z;
        prev_c = code;
      }
      int separated = 0;
      for (int i = 0; i < 100000; ++i) {
        const double a = near + rng.uniform() * (far - near) * 0.9;
        const double b = a + c.step() * (1 + 1e-7) * (1 + 4 * rng.uniform());
        const float fa = static_cast<float>(a), fb = static_cast<float>(b);
        if (!(static_cast<double>(fb) - fa >= c.step() * (1 + 1e-7)) || fb > far) continue;
        ++separated;
        ASSERT_LT(c.encode(fa), c.encode(fb)) << a << " " << b;
      }
      EXPECT_GT(separated, 1000);
    }
}

// The validity mask: make_valid clears exactly the stale pixels of the range it is given, nothing
// outside it (pieces that share a row must not touch each other), across word boundaries.
// A mask that tracks activity gives the encoder the runs that reading the pixels gives, after a
// load and after blending a sparse piece on top; after a dense piece (whose pixels it takes for
// active unread) it may send more pixels, which blend to the same bytes.
TEST(SparseCodec, TrackedActivityEncodesAsReadingThePixels) {
  const std::int64_t width = 97, height = 7, n = width * height;
  for_each_piece_case(7011, [&](const WireFormat& w, Pattern p, bool front, std::uint64_t seed) {
    const DepthCodec codec{w.depth, 0.0, 1.0};
    const Image src = make_source(w, n, p, seed);
    Work a = empty_work(w, width, height), b = a;
    ValidMask ta, tb;
    ta.reset(n, true);
    tb.reset(n, false);
    load_active(w, codec, !w.alpha, src, 0, a.planes(), 0, n, ta, true);
    load_active(w, codec, !w.alpha, src, 0, b.planes(), 0, n, tb, true);
    const Range r{13, n - 21};
    auto same_encoding = [&](bool exact, const char* when) {
      SCOPED_TRACE(when);
      Work ca = a, cb = b;  // encoding may compact in place
      std::vector<RunWord> ra(static_cast<std::size_t>(n)), rb(ra.size());
      const PieceHeader ha =
          encode_piece(w, ca.planes(), ta, r, ra.data() + r.begin, Encoding::sparse, false);
      const PieceHeader hb =
          encode_piece(w, cb.planes(), tb, r, rb.data() + r.begin, Encoding::sparse, false);
      if (exact) {
        EXPECT_EQ(ha.dense, hb.dense);
        EXPECT_EQ(ha.active, hb.active);
        EXPECT_EQ(ha.runs, hb.runs);
        const auto words = static_cast<std::ptrdiff_t>(std::min(ha.runs, hb.runs));
        EXPECT_TRUE(std::equal(
            ra.begin() + r.begin, ra.begin() + r.begin + words, rb.begin() + r.begin,
            [](RunWord x, RunWord y) { return x.skip == y.skip && x.count == y.count; }));
        EXPECT_TRUE(ca.color == cb.color);
        EXPECT_TRUE(same_bytes(ca.depth.data(), cb.depth.data(), ca.depth.size() * 4));
      } else {
        EXPECT_GE(ha.dense ? r.size() : ha.active, hb.dense ? r.size() : hb.active);
      }
      // Either piece blended onto the same accumulator gives the same bytes.
      Work xa = make_work(w, width, height, Pattern::random, seed + 7), xb = xa;
      ValidMask va, vb;
      va.reset(n);
      va.set(0, n);
      vb = va;
      blend_piece(w, piece_at(w, ha, ca.planes(), r, ra.data() + r.begin), xa.planes(), va, r,
                  front);
      blend_piece(w, piece_at(w, hb, cb.planes(), r, rb.data() + r.begin), xb.planes(), vb, r,
                  front);
      EXPECT_TRUE(xa.color == xb.color);
      EXPECT_TRUE(same_bytes(xa.depth.data(), xb.depth.data(), xa.depth.size() * 4));
    };
    same_encoding(true, "loaded");
    for (const Encoding e : {Encoding::sparse, Encoding::dense}) {
      Work sender = make_work(w, width, height, Pattern::spans, seed + 99);
      ValidMask vs;
      vs.reset(n);
      vs.set(0, n);
      std::vector<RunWord> runs(static_cast<std::size_t>(n));
      const Range x{5, n - 3};
      const PieceHeader h = encode_piece(w, sender.planes(), vs, x, runs.data() + x.begin, e);
      const PieceView v = piece_at(w, h, sender.planes(), x, runs.data() + x.begin);
      blend_piece(w, v, a.planes(), ta, x, front);
      blend_piece(w, v, b.planes(), tb, x, front);
      EXPECT_TRUE(a.color == b.color);
      EXPECT_TRUE(same_bytes(a.depth.data(), b.depth.data(), a.depth.size() * 4));
      same_encoding(e == Encoding::sparse,
                    e == Encoding::sparse ? "after a sparse piece" : "after a dense piece");
    }
  });
}

// Pixels lent by the load (left in the input for the first blend) blend to the bytes that loading
// them would have given, for every wire format, pattern and side, with dense, sparse and empty
// pieces and with -0 channels, background depths and a second piece after the first, with rows in
// order and interleaved; the working planes start as garbage, so a lent pixel read from them (or
// from the wrong input row), or one left unsettled, shows.
TEST(SparseCodec, BorrowedPixelsBlendAsLoadedOnes) {
  const std::int64_t width = 301, height = 7, n = width * height;
  const Range r{13, n - 21};
  int lent_cases = 0, lent_over = 0;
  for_each_piece_case(9011, [&](const WireFormat& w, Pattern p, bool front, std::uint64_t seed) {
    const DepthCodec codec{w.depth, 0.0, 1.0};
    // The input in the working format; in its second half, depth at the far plane and -0
    // channels here and there (which the load must write, so those chunks are not lent).
    const Image wide = make_source(w, n, p, seed);
    Image src(ImageDesc{n, 1, w.work, true});
    convert(wide, src.view());
    for (std::int64_t i = n / 2; i < n; i += 37) src.set_depth(i, 1.0f);
    if (w.work != ColorFormat::rgba8)
      for (std::int64_t i = n / 2 + 5; i < n; i += 101) {
        const Rgba32f c = src.get(i);
        src.set(i, {-0.0f, c.g, c.b, c.a});
      }
    const ConstImageView in = src;
    for (const int parts : {1, 3})
      for (const Encoding e : {Encoding::sparse, Encoding::dense})
        for (const Pattern sp : {Pattern::none, Pattern::spans, Pattern::random}) {
          SCOPED_TRACE(std::string(to_string(e)) + " sender pattern " +
                       std::to_string(static_cast<int>(sp)) + " interleave " +
                       std::to_string(parts));
          // Working row -> image row, and back; the load goes row by row as a compositor's does.
          const std::vector<std::int64_t> rows =
              parts > 1 ? interleaved_rows(height, parts) : std::vector<std::int64_t>{};
          std::vector<std::int64_t> row_of(static_cast<std::size_t>(height));
          for (std::int64_t y = 0; y < height; ++y)
            row_of[static_cast<std::size_t>(rows.empty() ? y : rows[static_cast<std::size_t>(y)])] =
                y;
          const Lender from{{const_cast<std::byte*>(in.color()), const_cast<float*>(in.depth())},
                            width,
                            width,
                            0,
                            0,
                            &rows};
          auto load = [&](Work& k, ValidMask& valid, Range lend) {
            std::int64_t active = 0;
            for (std::int64_t y = 0; y < height; ++y)
              active += load_active(w, codec, !w.alpha, in, y * width, k.planes(),
                                    row_of[static_cast<std::size_t>(y)] * width, width, valid, true,
                                    1.0f, lend)
                            .active;
            return active;
          };
          Work a = empty_work(w, width, height);
          std::fill(a.color.begin(), a.color.end(), std::byte{0xcd});
          std::fill(a.depth.begin(), a.depth.end(), -3.0f);
          Work b = a;
          ValidMask ta, tb;
          ta.reset(n, true);
          tb.reset(n, true, true);
          EXPECT_EQ(load(a, ta, {}), load(b, tb, r)) << "active pixels counted";
          if (tb.find_borrowed(0, n, true) < n) {
            ++lent_cases;
            lent_over += w.mode == Mode::over;
          }
          Work sender = make_work(w, width, height, sp, seed + 99);
          ValidMask vs = all_valid(width, height);
          std::vector<RunWord> runs(static_cast<std::size_t>(n));
          const PieceHeader h = encode_piece(w, sender.planes(), vs, r, runs.data() + r.begin, e);
          const PieceView v = piece_at(w, h, sender.planes(), r, runs.data() + r.begin);
          EXPECT_EQ(blend_piece(w, v, a.planes(), ta, r, front),
                    blend_piece(w, v, b.planes(), tb, r, front, &from));
          tb.end_lending();
          EXPECT_EQ(tb.find_borrowed(0, n, true), n);
          EXPECT_TRUE(a.color == b.color);
          EXPECT_TRUE(same_bytes(a.depth.data(), b.depth.data(), a.depth.size() * 4));
          blend_piece(w, v, a.planes(), ta, r, !front);
          blend_piece(w, v, b.planes(), tb, r, !front, &from);
          EXPECT_TRUE(a.color == b.color);
          EXPECT_TRUE(same_bytes(a.depth.data(), b.depth.data(), a.depth.size() * 4));
        }
  });
  EXPECT_GT(lent_cases, 60) << "lending happened in only " << lent_cases << " cases";
  EXPECT_GT(lent_over, 10) << "lending happened in over mode in only " << lent_over << " cases";
}

// Own pixels the load left unread (OwnCheck: valid and borrowed, rgba32f over, the identity wire
// and the rgba16f and rgba8 wires) blend and settle to the bytes, the activity marks and the active
// count that loading them first gives: every pattern of own and incoming activity, both sides,
// dense, sparse and empty pieces,
// rows in order and interleaved, a second piece after the first; own pixels with -0 channels, -0
// pixels and, in front of an alpha above 1, a -0 over a +0 (the one case where over tells them
// apart). A non-finite own pixel is reported (failed), whether blended or settled.
TEST(SparseCodec, UncheckedOwnPixelsBlendAsLoadedOnes) {
  const std::int64_t width = 301, height = 7, n = width * height;
  const Range r{13, n - 21};
  std::uint64_t seed = 7001;
  int negative_zero_differs = 0;
  for (const ColorFormat wc : kFormats)
    for (const Pattern p : kPatterns)
      for (const bool front : {true, false})
        for (const int parts : {1, 3})
          for (const Encoding e : {Encoding::sparse, Encoding::dense})
            for (const Pattern sp : {Pattern::none, Pattern::spans, Pattern::random, Pattern::all})
              for (const bool nan : {false, true}) {
                ++seed;
                const WireFormat w =
                    WireFormat::of(Mode::over, ColorFormat::rgba32f, wc, true, DepthWire::f32);
                const DepthCodec codec{w.depth, 0.0, 1.0};
                SCOPED_TRACE("wire " + std::string(to_string(wc)) + " pattern " +
                             std::to_string(static_cast<int>(p)) + (front ? " front " : " back ") +
                             std::string(to_string(e)) + " sender pattern " +
                             std::to_string(static_cast<int>(sp)) + " interleave " +
                             std::to_string(parts) + (nan ? " NaN" : ""));
                Image src = make_source(w, n, p, seed);
                for (std::int64_t i = 3; i < n; i += 29) {
                  const Rgba32f c = src.get(i);
                  src.set(i, {-0.0f, c.g, c.b, c.a});
                }
                for (std::int64_t i = 5; i < n; i += 41) src.set(i, {-0.0f, -0.0f, -0.0f, -0.0f});
                for (std::int64_t i = 7; i < n; i += 43) src.set(i, {0.25f, -0.0f, 0.5f, 1.5f});
                // A NaN where an incoming piece reaches it (pattern all) or not (none).
                if (nan) src.set(r.begin + 2 * width + 17, {0.5f, std::nanf(""), 0.5f, 0.5f});
                const ConstImageView in = src;
                const std::vector<std::int64_t> rows =
                    parts > 1 ? interleaved_rows(height, parts) : std::vector<std::int64_t>{};
                std::vector<std::int64_t> row_of(static_cast<std::size_t>(height));
                for (std::int64_t y = 0; y < height; ++y)
                  row_of[static_cast<std::size_t>(
                      rows.empty() ? y : rows[static_cast<std::size_t>(y)])] = y;
                const Lender from{
                    {const_cast<std::byte*>(in.color()), nullptr}, width, width, 0, 0, &rows};
                Work a = empty_work(w, width, height);
                std::fill(a.color.begin(), a.color.end(), std::byte{0xcd});
                Work b = a;
                ValidMask ta, tb;
                ta.reset(n, true);
                tb.reset(n, true, true);
                std::int64_t loaded = 0, left = 0;
                bool nonfinite = false;
                for (std::int64_t y = 0; y < height; ++y) {
                  const std::int64_t d = row_of[static_cast<std::size_t>(y)] * width;
                  const LoadStats st = load_active(w, codec, false, in, y * width, a.planes(), d,
                                                   width, ta, true, 1.0f, {});
                  loaded += st.active;
                  nonfinite = nonfinite || st.nonfinite;
                  // b: the part in r unread, the rest loaded.
                  const std::int64_t lb = std::clamp(r.begin, d, d + width);
                  const std::int64_t le = std::clamp(r.end, lb, d + width);
                  auto part = [&](std::int64_t pb, std::int64_t pe) {
                    if (pb < pe)
                      left += load_active(w, codec, false, in, y * width + (pb - d), b.planes(), pb,
                                          pe - pb, tb, true, 1.0f, {})
                                  .active;
                  };
                  part(d, lb);
                  part(le, d + width);
                  if (lb < le) {
                    tb.set(lb, le);
                    tb.lend(lb, le);
                  }
                }
                EXPECT_EQ(nonfinite, nan);
                Work sender = make_work(w, width, height, sp, seed + 99);
                ValidMask vs = all_valid(width, height);
                std::vector<RunWord> runs(static_cast<std::size_t>(n));
                const PieceHeader h =
                    encode_piece(w, sender.planes(), vs, r, runs.data() + r.begin, e);
                const PieceView v = piece_at(w, h, sender.planes(), r, runs.data() + r.begin);
                OwnCheck check;
                EXPECT_EQ(blend_piece(w, v, a.planes(), ta, r, front),
                          blend_piece(w, v, b.planes(), tb, r, front, &from, std::nullopt, &check));
                tb.end_lending();
                EXPECT_EQ(check.failed.load(), nan);
                if (nan) continue;  // the frame fails: the working image is not used
                EXPECT_EQ(loaded, left + check.active.load()) << "active pixels counted";
                // The pixels of r, and their activity marks.
                // (A stale pixel is empty: its bytes are garbage.)
                auto same_pixels = [&](Range x) {
                  for (std::int64_t i = x.begin; i < x.end; ++i) {
                    std::byte pa[16] = {}, pb[16] = {};
                    if (ta.find(i, i + 1, true) == i) std::memcpy(pa, a.color.data() + i * 16, 16);
                    if (tb.find(i, i + 1, true) == i) std::memcpy(pb, b.color.data() + i * 16, 16);
                    if (std::memcmp(pa, pb, 16) != 0) return false;
                  }
                  return true;
                };
                EXPECT_TRUE(same_pixels(r));
                std::vector<Range> aa, ab;
                ta.for_active(r, [&](std::int64_t i, std::int64_t j) { aa.push_back({i, j}); });
                tb.for_active(r, [&](std::int64_t i, std::int64_t j) { ab.push_back({i, j}); });
                EXPECT_TRUE(aa == ab) << "activity marks";
                // The same blend with the own pixels as they are in the input (-0 kept).
                if (!w.identity()) continue;
                Work c = empty_work(w, width, height);
                ValidMask tc = all_valid(width, height);
                for (std::int64_t i = r.begin; i < r.end; ++i)
                  std::memcpy(c.color.data() + i * 16, in.color() + from.at(i) * 16, 16);
                blend_piece(w, v, c.planes(), tc, r, front);
                for (std::int64_t i = r.begin; i < r.end; ++i) {
                  std::byte pa[16] = {};
                  if (ta.find(i, i + 1, true) == i) std::memcpy(pa, a.color.data() + i * 16, 16);
                  if (std::memcmp(pa, c.color.data() + i * 16, 16) != 0) {
                    ++negative_zero_differs;
                    break;
                  }
                }
                blend_piece(w, v, a.planes(), ta, r, !front);
                blend_piece(w, v, b.planes(), tb, r, !front);
                EXPECT_TRUE(same_pixels(r));
              }
  EXPECT_GT(negative_zero_differs, 10) << "the -0 case made no difference";
}

// Over mode's frame load of colour in the working format (load_active) writes the bytes, counts
// and marks the pixels that load_pixels gives, for channels that are 0, -0, negative, tiny and
// ordinary, and rgba8 words with alpha alone, with and without tracking. The pixels it leaves
// stale are background in load_pixels' output. The load is started at every offset of a cache
// line (its chunks begin where the input is aligned, so the first chunk's length follows where
// the allocator put the buffer).
TEST(SparseCodec, OverLoadCopiesCanonicalColour) {
  const std::int64_t n = 1000;
  for (const ColorFormat f : kFormats)
    for (const bool track : {false, true})
      for (std::int64_t s = 0; s < 16; ++s) {
        SCOPED_TRACE(std::string(to_string(f)) + (track ? " tracked" : "") + " from " +
                     std::to_string(s));
        const WireFormat w = WireFormat::of(Mode::over, f, f, true, DepthWire::f32);
        const std::size_t bpp = bytes_per_pixel(f);
        Image src(ImageDesc{n + s, 1, f, false});
        auto* px = reinterpret_cast<std::byte*>(src.view().color());
        Rng rng(17);
        const float specials[] = {0.0f, -0.0f, -0.25f, 1e-30f, 0.5f, 1.0f};
        for (std::int64_t i = 0; i < n + s; ++i) {
          if (f == ColorFormat::rgba8) {
            const std::uint32_t words[] = {0u, 0x80000000u, 0x00000080u, 0x80808080u, 0xffffffffu};
            const std::uint32_t v = words[rng.below(5)];
            std::memcpy(px + static_cast<std::size_t>(i) * 4, &v, 4);
            continue;
          }
          Rgba32f c;
          float* ch[] = {&c.r, &c.g, &c.b, &c.a};
          for (float* v : ch) *v = specials[rng.below(6)];
          if ((i - s) % 7 == 0) c = {-0.0f, -0.0f, -0.0f, -0.0f};
          src.set(i, c);
        }
        Work a = empty_work(w, n, 1), b = a;
        ValidMask vb;
        vb.reset(n, track);
        const DepthCodec codec{w.depth, 0.0, 1.0};
        const std::int64_t want = load_pixels(w, codec, false, src, s, a.planes(), 0, n);
        const LoadStats got = load_active(w, codec, false, src, s, b.planes(), 0, n, vb, true);
        EXPECT_EQ(got.active, want);
        std::int64_t stale_active = 0;
        vb.for_stale({0, n}, [&](std::int64_t x, std::int64_t y) {
          for (std::int64_t i = x; i < y; ++i)
            for (std::size_t j = 0; j < bpp; ++j)
              stale_active += a.color[static_cast<std::size_t>(i) * bpp + j] != std::byte{0};
        });
        EXPECT_EQ(stale_active, 0) << "load_active left pixels stale that are not background";
        EXPECT_TRUE(same_bytes(a.color.data(), b.color.data(), static_cast<std::size_t>(n) * bpp));
        if (track) {
          std::int64_t marked = 0;
          vb.for_active({0, n}, [&](std::int64_t x, std::int64_t y) { marked += y - x; });
          EXPECT_EQ(marked, want);
        }
      }
}

TEST(SparseCodec, ValidMaskClearsOnlyWhatBecomesValid) {
  WireFormat w;
  w.mode = Mode::z;
  w.work = w.color = ColorFormat::rgba8;
  const std::int64_t n = 300;
  std::vector<std::byte> c(static_cast<std::size_t>(n * 4), std::byte{0x77});
  std::vector<float> z(static_cast<std::size_t>(n), 0.125f);
  const Planes p{c.data(), z.data()};
  ValidMask s;
  s.reset(n);
  s.set(60, 70);
  s.set(130, 200);
  std::vector<Range> seen;
  s.for_valid({0, n}, [&](std::int64_t b, std::int64_t e) { seen.push_back({b, e}); });
  EXPECT_EQ(seen, (std::vector<Range>{{60, 70}, {130, 200}}));
  EXPECT_TRUE(s.all_valid({130, 200}));
  EXPECT_FALSE(s.all_valid({129, 200}));
  s.make_valid(w, p, {65, 140});  // clears [70, 130) only
  for (std::int64_t i = 0; i < n; ++i) {
    const bool cleared = i >= 70 && i < 130;
    SCOPED_TRACE(i);
    EXPECT_EQ(z[static_cast<std::size_t>(i)], cleared ? kEmptyDepth : 0.125f);
    EXPECT_EQ(c[static_cast<std::size_t>(i * 4)], cleared ? std::byte{0} : std::byte{0x77});
  }
  seen.clear();
  s.for_valid({0, n}, [&](std::int64_t b, std::int64_t e) { seen.push_back({b, e}); });
  EXPECT_EQ(seen, (std::vector<Range>{{60, 200}}));
  seen.clear();
  s.for_valid({100, 150}, [&](std::int64_t b, std::int64_t e) { seen.push_back({b, e}); });
  EXPECT_EQ(seen, (std::vector<Range>{{100, 150}}));
}

TEST(SparseCodec, InterleavedRowsArePermutationsDealtRoundRobin) {
  for (std::int64_t h : {0, 1, 2, 7, 503})
    for (int parts : {1, 2, 3, 8, 600})
      for (std::int64_t block : {1, 2, 5, 16}) {
        SCOPED_TRACE("height " + std::to_string(h) + " parts " + std::to_string(parts) + " block " +
                     std::to_string(block));
        const std::vector<std::int64_t> rows = interleaved_rows(h, parts, block);
        ASSERT_EQ(static_cast<std::int64_t>(rows.size()), h);
        std::vector<std::int64_t> sorted = rows;
        std::sort(sorted.begin(), sorted.end());
        for (std::int64_t y = 0; y < h; ++y) EXPECT_EQ(sorted[static_cast<std::size_t>(y)], y);
        // Classes in order, each its blocks in order: a row follows the one before it in its
        // block, or starts the class's next block, parts blocks on.
        auto cls = [&](std::int64_t y) { return y / block % parts; };
        for (std::size_t v = 1; v < rows.size(); ++v) {
          const std::int64_t y = rows[v], x = rows[v - 1];
          if (cls(y) != cls(x)) {
            EXPECT_EQ(cls(y), cls(x) + 1);
            EXPECT_EQ(y, cls(y) * block);
          } else if (y % block != 0) {
            EXPECT_EQ(y, x + 1);
          } else {
            EXPECT_EQ(y, (x / block + parts) * block);
          }
        }
      }
}

// Blocks of about kInterleaveBlockPixels, every class at least kInterleaveBlocks of them where
// the image has the rows, else single rows.
TEST(SparseCodec, InterleaveBlocksAreLongButSampleTheImage) {
  EXPECT_EQ(interleave_block(2048, 2048, 4), 16);  // 32768 pixels, 32 blocks a class
  EXPECT_EQ(interleave_block(1000, 4000, 4), 33);  // rounded up to whole rows
  EXPECT_EQ(interleave_block(2048, 256, 4), 8);    // 8 blocks a class
  EXPECT_EQ(interleave_block(37, 23, 4), 1);       // small: single rows
  EXPECT_EQ(interleave_block(64, 64, 64), 1);
  EXPECT_EQ(interleave_block(0, 0, 4), 1);
  for (std::int64_t w : {1, 7, 640, 4096})
    for (std::int64_t h : {1, 9, 480, 4096})
      for (int parts : {2, 3, 8}) {
        const std::int64_t b = interleave_block(w, h, parts);
        EXPECT_GE(b, 1);
        if (b > 1) {
          EXPECT_GE(h / (b * parts), kInterleaveBlocks);
          EXPECT_LT((b - 1) * w, kInterleaveBlockPixels);
        }
      }
}

// The engine's typed conversions agree bit for bit with convert() from runtime/image.hpp: every
// rgba8 value, every half bit pattern, and floats around every rounding boundary plus specials.
TEST(SparseCodec, TypedConversionsMatchConvert) {
  std::vector<Rgba32f> floats;
  auto add = [&](float v) { floats.push_back({v, -v, v * 0.5f, std::nextafter(v, 2.0f)}); };
  for (float v : {0.0f, -0.0f, 1.0f, 2.0f, -1.0f, std::numeric_limits<float>::infinity(),
                  -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN(),
                  std::numeric_limits<float>::denorm_min(), std::numeric_limits<float>::min(),
                  65504.0f, 65520.0f, 1e-8f, 6.1e-5f})
    add(v);
  for (int k = 0; k <= 255; ++k) {  // rgba8 rounding boundaries (k + 1/2) / 255 and neighbours
    const float b = (k + 0.5f) / 255.0f;
    add(b);
    add(std::nextafter(b, 0.0f));
    add(std::nextafter(b, 1.0f));
    add(k / 255.0f);
  }
  for (std::uint32_t h = 0; h < 0x10000; ++h) {  // half rounding boundaries: midpoints of halves
    Imath::half a, b;
    a.setBits(static_cast<std::uint16_t>(h));
    b.setBits(static_cast<std::uint16_t>(h + 1 <= 0xffff ? h + 1 : h));
    const float lo = a, hi = b;
    if (std::isfinite(lo) && std::isfinite(hi)) add(0.5f * (lo + hi));
  }
  Rng rng(3);
  for (int i = 0; i < 20000; ++i) add(static_cast<float>(rng.uniform() * 4 - 2));
  Image src32(ImageDesc{static_cast<std::int64_t>(floats.size()), 1, ColorFormat::rgba32f, false});
  for (std::size_t i = 0; i < floats.size(); ++i)
    std::memcpy(src32.view().color() + i * 16, &floats[i], 16);
  Image src16(ImageDesc{0x4000, 1, ColorFormat::rgba16f, false});
  for (std::uint32_t i = 0; i < 0x4000; ++i) {
    const std::uint16_t c[4] = {
        static_cast<std::uint16_t>(4 * i), static_cast<std::uint16_t>(4 * i + 1),
        static_cast<std::uint16_t>(4 * i + 2), static_cast<std::uint16_t>(4 * i + 3)};
    std::memcpy(src16.view().color() + i * 8, c, 8);
  }
  Image src8(ImageDesc{256, 1, ColorFormat::rgba8, false});
  for (int i = 0; i < 256; ++i) {
    const std::uint8_t c[4] = {static_cast<std::uint8_t>(i), static_cast<std::uint8_t>(255 - i),
                               static_cast<std::uint8_t>(i ^ 0x55), static_cast<std::uint8_t>(i)};
    std::memcpy(src8.view().color() + i * 4, c, 4);
  }
  for (const Image* src : {&src8, &src16, &src32})
    for (ColorFormat to : kFormats) {
      const std::int64_t n = src->desc().width;
      Image want(ImageDesc{n, 1, to, false}), got(ImageDesc{n, 1, to, false});
      convert(src->view(), want.view());
      convert_colors(src->desc().color, src->view().color(), to, got.view().color(), n);
      EXPECT_TRUE(same_bytes(want.view().color(), got.view().color(), want.desc().color_bytes()))
          << to_string(src->desc().color) << " -> " << to_string(to);
    }
}

TEST(SparseCodec, NamesParse) {
  EXPECT_EQ(parse_encoding("sparse"), Encoding::sparse);
  EXPECT_EQ(parse_encoding(to_string(Encoding::dense)), Encoding::dense);
  EXPECT_THROW(parse_encoding("rle"), Error);
  for (DepthWire d : {DepthWire::f32, DepthWire::u16, DepthWire::u24})
    EXPECT_EQ(parse_depth_wire(to_string(d)), d);
  EXPECT_THROW(parse_depth_wire("u8"), Error);
  EXPECT_EQ(parse_mode("depth"), Mode::depth);
  EXPECT_EQ(to_string(Mode::depth), "depth");
}

// A peer's header and run words are untrusted (tests/fuzz/fuzz_piece.cpp found run words that
// overran the piece's range, and blend and decode followed them out of the planes). valid_header
// is the receiver's rule for headers; valid_runs tells corrupt words apart; and whatever the words
// say, blending and decoding stay inside the range and the carried pixels.
TEST(SparseCodec, UntrustedHeadersAndRuns) {
  const WireFormat w =
      WireFormat::of(Mode::z, ColorFormat::rgba32f, ColorFormat::rgba32f, true, DepthWire::f32);
  const Range r{2, 6};  // four pixels of a six-pixel image, with two more as sentinels
  const PieceHeader good{4, 2, 1, 0};
  EXPECT_TRUE(valid_header(good, r, w));
  EXPECT_TRUE(valid_header(PieceHeader::dense_of(4), r, w));
  EXPECT_FALSE(valid_header(PieceHeader{5, 2, 1, 0}, r, w));  // not the range's size
  EXPECT_FALSE(valid_header(PieceHeader{4, 5, 1, 0}, r, w));  // more active than pixels
  EXPECT_FALSE(valid_header(PieceHeader{4, 2, 5, 0}, r, w));  // more words than pixels
  EXPECT_FALSE(valid_header(PieceHeader{4, 2, 1, 2}, r, w));  // dense is 0 or 1
  // Dense with run words: the layout would put the pixels after 16 bytes of words, beyond the
  // buffer (the fuzzer's second finding).
  EXPECT_FALSE(valid_header(PieceHeader{4, 4, 4, 1}, r, w));
  EXPECT_LE(BufferLayout::of(PieceHeader::dense_of(4), w).end, encoded_bound(w, 4) + 128);
  EXPECT_FALSE(valid_header(PieceHeader{4, 4, 4, 0}, r, w));  // sparse larger than dense
  EXPECT_FALSE(valid_header(PieceHeader{4, ~0ull, 1, 0}, r, w));

  // One word {skip 3, count 2}: the second pixel would land beyond the range.
  const RunWord over[1] = {{3, 2}};
  const RunWord fits[1] = {{1, 2}};
  EXPECT_FALSE(valid_runs(good, over, r));
  EXPECT_TRUE(valid_runs(good, fits, r));
  EXPECT_FALSE(valid_runs(PieceHeader{4, 1, 1, 0}, fits, r));  // names more than `active`

  std::vector<float> zin = {0.25f, 0.5f};
  std::vector<Rgba32f> cin = {{1, 0, 0, 1}, {0, 1, 0, 1}};
  const PieceView v{good, over, reinterpret_cast<const std::byte*>(cin.data()),
                    reinterpret_cast<const std::byte*>(zin.data())};
  const Rgba32f sentinel{7, 7, 7, 7};
  std::vector<Rgba32f> color(8, sentinel);
  std::vector<float> depth(8, 9.0f);
  const Planes acc{reinterpret_cast<std::byte*>(color.data()), depth.data()};
  ValidMask valid;
  valid.reset(8);
  EXPECT_EQ(blend_piece(w, v, acc, valid, r, true), 1);  // the word is cut at the range's end
  EXPECT_EQ(depth[5], 0.25f);
  EXPECT_EQ(depth[6], 9.0f);
  EXPECT_EQ(color[6].r, 7.0f);

  Image out(ImageDesc{8, 1, ColorFormat::rgba32f, true});
  out.set_depth(6, 3.0f);
  decode_piece(w, DepthCodec{}, v, r, out.view(), {}, true);
  EXPECT_EQ(out.depth(5), 0.25f);
  EXPECT_EQ(out.depth(6), 3.0f);  // untouched beyond the range

  // Compacted pieces: words naming more pixels than the piece carries stop at what it carries.
  const RunWord many[2] = {{0, 1}, {0, 3}};
  const PieceView v2{PieceHeader{4, 2, 2, 0}, many, reinterpret_cast<const std::byte*>(cin.data()),
                     reinterpret_cast<const std::byte*>(zin.data())};
  EXPECT_FALSE(valid_runs(v2.h, many, r));
  valid.reset(8);
  EXPECT_EQ(blend_piece(w, v2, acc, valid, r, true), 2);
}

}  // namespace
}  // namespace numacomp
