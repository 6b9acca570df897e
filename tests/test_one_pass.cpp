// The one-pass kernel (cuda_plan_pass, collectives/cuda/blend_kernels.hpp) emulated on the host
// against the CPU Compositor, under mpirun at P = 1, 2, 3, 4, 5, 8: for every strategy valid at P,
// identity and random visibility orders, z, over and depth mode, every precision, odd sizes and
// inputs with NaN depths, depth ties (+0 and -0 among them) and -0 colour channels, the plan's
// program (plan_program) run over every rank's input gives the gathered result byte for byte.
// This is what lets ranks sharing one GPU composite in one pass: a GPU run checks the same kernel
// body on the device (cuda_engine), this test checks its logic and the program everywhere.
//
// Inputs are a pure function of (seed, rank, pixel) (test_util.hpp), so the root regenerates every
// rank's input and runs the emulated pass itself.
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "collectives/cuda/blend_emulation.hpp"
#include "collectives/plan.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Content;
using test::ImageSpec;
using test::rank;
using test::ranks;
using test::world;

// Rank r's input: the spec's pixels, then in float formats some channels -0 (over mode's load
// clears them; z mode keeps them where they win), at the same channels on every rank, so a -0
// survives the blends unless the loads clear it.
Image input_of(const ImageDesc& d, const ImageSpec& spec, int r) {
  Image im = test::make_image(d, spec, r);
  if (d.color == ColorFormat::rgba8) return im;
  const std::size_t channel = d.color == ColorFormat::rgba32f ? 4 : 2;
  std::byte* c = im.view().color();
  for (std::int64_t i = 0; i < d.pixels(); i += 5) {
    std::byte* at =
        c + static_cast<std::size_t>(i) * 4 * channel + static_cast<std::size_t>(i % 4) * channel;
    if (channel == 4) {
      const std::uint32_t neg = 0x80000000u;
      if (i % 2 == 0) std::memcpy(at, &neg, 4);
    } else {
      const std::uint16_t neg = 0x8000u;
      if (i % 2 == 0) std::memcpy(at, &neg, 2);
    }
  }
  return im;
}

// The contents the cases cycle through.
Content content_of(int c) {
  return c % 3 == 0 ? Content::sparse : c % 3 == 1 ? Content::ties : Content::translucent;
}

CompositeOptions options_of(Mode mode, ColorFormat fmt, const Strategy& strategy) {
  CompositeOptions o;
  o.mode = mode;
  o.precision = fmt;
  o.strategy = strategy;
  o.transport = "mpi";
  return o;
}

// The pass's output against the gathered result: depth alone in depth mode, else every byte.
void expect_same_result(Mode mode, const Image& got, const Image& want, const std::string& what) {
  const ImageDesc& d = want.desc();
  if (mode == Mode::depth) {
    EXPECT_EQ(0, std::memcmp(got.view().depth(), want.view().depth(), d.depth_bytes())) << what;
  } else {
    EXPECT_TRUE(test::same_bytes(got.view(), want.view(), Range{0, d.pixels()}))
        << what << ": " << test::first_difference(got.view(), want.view(), Range{0, d.pixels()});
  }
}

TEST(OnePass, EmulatedPassEqualsTheCompositor) {
  const int P = ranks();
  int cases = 0;
  for (const Mode mode : {Mode::z, Mode::over, Mode::depth})
    for (const ColorFormat fmt : test::kFormats)
      for (const Strategy& strategy : test::strategies_for(P))
        for (const bool shuffled : {false, true})
          for (const auto& [w, h] : {std::pair<int, int>{1, 1}, {7, 5}, {33, 17}}) {
            const Content content = content_of(cases++);
            CompositeOptions o = options_of(mode, fmt, strategy);
            o.order = shuffled ? test::random_order(P, 7u + static_cast<unsigned>(cases))
                               : std::vector<int>{};
            o.root = (cases * 5) % P;
            const bool z = mode != Mode::over;
            const ImageDesc in_desc{w, h, fmt, z};
            const ImageDesc out_desc{w, h, fmt, true};  // over mode: depth +infinity
            const ImageSpec spec{content, 11u + static_cast<unsigned>(cases)};
            Compositor c(world(), w, h, o);
            const Image mine = input_of(in_desc, spec, rank());
            Image out = rank() == o.root ? Image(out_desc) : Image();
            c.composite(mine.view(), rank() == o.root ? out.view() : ImageView());
            if (rank() != o.root) continue;

            std::vector<Image> inputs;
            std::vector<BlendSource> sources;
            for (int r = 0; r < P; ++r) inputs.push_back(input_of(in_desc, spec, r));
            for (const Image& im : inputs)
              sources.push_back(BlendSource{mode == Mode::depth ? nullptr : im.view().color(),
                                            z ? im.view().depth() : nullptr});
            Image got(out_desc);
            test::fill_bytes(got.view(), 0xa5);
            const PlanProgram prog = plan_program(c.plan());
            cuda_emulation::plan_pass(fmt, mode, prog, sources.data(),
                                      mode == Mode::depth ? nullptr : got.view().color(),
                                      got.view().depth(), in_desc.pixels());
            const std::string what = std::string(to_string(mode)) + " " +
                                     std::string(to_string(fmt)) + " " + strategy.to_string() +
                                     " order " + test::to_string(c.plan().order) + " " +
                                     std::to_string(w) + "x" + std::to_string(h) + " " +
                                     std::string(test::to_string(content));
            expect_same_result(mode, got, out, what);
          }
  EXPECT_GT(cases, 0);
}

// The tiled pass: ranks whose tiles are flagged by the caller (rank % 3 == 0) composite as their
// input with those tiles cleared, whatever the tiles hold; ranks whose tiles the engine finds
// (rank % 3 == 1, find_tiles, which also copies the pixels) and ranks without tiles (the rest, as
// the root's own input) composite as their input. Byte for byte the CPU Compositor's result on
// those inputs.
TEST(OnePass, TiledPassEqualsTheCompositorOnWhatTheTilesLeave) {
  const int P = ranks();
  int cases = 0;
  for (const Mode mode : {Mode::z, Mode::over, Mode::depth})
    for (const ColorFormat fmt : test::kFormats)
      for (const Strategy& strategy : test::strategies_for(P))
        for (const auto& [w, h] : {std::pair<int, int>{1, 1}, {33, 17}, {70, 65}}) {
          const Content content = content_of(cases++);
          CompositeOptions o = options_of(mode, fmt, strategy);
          o.order = cases % 2 ? test::random_order(P, 5u + static_cast<unsigned>(cases))
                              : std::vector<int>{};
          o.root = (cases * 3) % P;
          const bool z = mode != Mode::over;
          const ImageDesc in_desc{w, h, fmt, z};
          const ImageDesc out_desc{w, h, fmt, true};
          const ImageSpec spec{content, 29u + static_cast<unsigned>(cases)};
          const unsigned tile_seed = 41u + static_cast<unsigned>(cases);
          auto composited_as = [&](int r) {
            const Image in = input_of(in_desc, spec, r);
            return r % 3 == 0 ? test::without_empty_tiles(in, test::tile_flags(w, h, tile_seed, r))
                              : in;
          };
          Compositor c(world(), w, h, o);
          const Image mine = composited_as(rank());
          Image out = rank() == o.root ? Image(out_desc) : Image();
          c.composite(mine.view(), rank() == o.root ? out.view() : ImageView());
          if (rank() != o.root) continue;

          std::vector<Image> inputs, copies;
          std::vector<std::vector<std::uint8_t>> tiles(static_cast<std::size_t>(P));
          std::vector<const std::uint8_t*> tile_ptrs;
          std::vector<BlendSource> sources;
          for (int r = 0; r < P; ++r) {
            inputs.push_back(input_of(in_desc, spec, r));
            copies.emplace_back(in_desc);
            test::fill_bytes(copies.back().view(), 0x5a);
          }
          const std::string what = std::string(to_string(mode)) + " " +
                                   std::string(to_string(fmt)) + " " + strategy.to_string() +
                                   " order " + test::to_string(c.plan().order) + " " +
                                   std::to_string(w) + "x" + std::to_string(h) + " " +
                                   std::string(test::to_string(content));
          for (int r = 0; r < P; ++r) {
            const auto ri = static_cast<std::size_t>(r);
            const ConstImageView in = inputs[ri].view();
            const ImageView cp = copies[ri].view();
            const void* color = mode == Mode::depth ? nullptr : in.color();
            const float* depth = z ? in.depth() : nullptr;
            if (r % 3 == 0) {
              tiles[ri] = test::tile_flags(w, h, tile_seed, r);
            } else if (r % 3 == 1) {
              tiles[ri].assign(static_cast<std::size_t>(TileMask::across(w) * TileMask::across(h)),
                               7);
              cuda_emulation::find_tiles(fmt, mode, color, depth, w, h, tiles[ri].data(),
                                         mode == Mode::depth ? nullptr : cp.color(),
                                         z ? cp.depth() : nullptr);
              // The copy is the input as it is, and the tiles found are exact: clearing the
              // others changes nothing.
              if (mode != Mode::depth) {
                EXPECT_EQ(0, std::memcmp(cp.color(), in.color(), in_desc.color_bytes())) << what;
              }
              if (z) {
                EXPECT_EQ(0, std::memcmp(cp.depth(), in.depth(), in_desc.depth_bytes())) << what;
              }
              // (Over mode's empty tiles may hold -0 channels, which the pass reads as +0; the
              // comparison of results below covers them.)
              if (z) {
                const Image c2 = test::without_empty_tiles(inputs[ri], tiles[ri]);
                for (std::int64_t i = 0; i < in_desc.pixels(); ++i) {
                  const float a = c2.depth(i), b = inputs[ri].depth(i);
                  EXPECT_TRUE(a == b || (a == kEmptyDepth && b != b))  // NaN: no fragment
                      << what << ": a tile holding a fragment at " << i << " was found empty";
                }
              }
              color = mode == Mode::depth ? nullptr : cp.color();
              depth = z ? cp.depth() : nullptr;
            }
            sources.push_back(BlendSource{color, depth});
            tile_ptrs.push_back(r % 3 == 2 ? nullptr : tiles[ri].data());
          }
          Image got(out_desc);
          test::fill_bytes(got.view(), 0xa5);
          cuda_emulation::plan_pass(fmt, mode, plan_program(c.plan()), sources.data(),
                                    mode == Mode::depth ? nullptr : got.view().color(),
                                    got.view().depth(), in_desc.pixels(), tile_ptrs.data(), w);
          expect_same_result(mode, got, out, what);
        }
  EXPECT_GT(cases, 0);
}

// Tiles flagged empty are cleared whole, and only they; NaN colour counts only in tiles not
// flagged empty; in z mode a tile whose only remarkable pixel is a NaN colour at +infinity depth
// is found active, so the pass's check sees it.
TEST(OnePass, TileClearsCountsAndFinds) {
  if (rank() != 0) return;
  for (const ColorFormat fmt : {ColorFormat::rgba16f, ColorFormat::rgba32f})
    for (const auto& [w, h] : {std::pair<int, int>{1, 1}, {33, 17}, {70, 65}, {64, 96}}) {
      const ImageDesc d{w, h, fmt, true};
      const ImageSpec spec{Content::translucent, 3u};
      const Image in = test::make_image(d, spec, 1);
      const std::vector<std::uint8_t> tiles = test::tile_flags(w, h, 9u, 2);
      Image got = in;
      cuda_emulation::clear_empty_tiles(fmt, got.view().color(), got.view().depth(), w, h,
                                        tiles.data());
      const Image want = test::without_empty_tiles(in, tiles);
      EXPECT_TRUE(test::same_bytes(got.view(), want.view(), Range{0, d.pixels()}))
          << w << "x" << h << ": "
          << test::first_difference(got.view(), want.view(), Range{0, d.pixels()});

      // One NaN channel per tile, at the tile's last pixel inside the image.
      Image bad(d);
      int in_active = 0;
      const std::int64_t tx = TileMask::across(w), ty = TileMask::across(h);
      for (std::int64_t t = 0; t < tx * ty; ++t) {
        const std::int64_t x = std::min<std::int64_t>((t % tx + 1) * TileMask::kSide, w) - 1;
        const std::int64_t y = std::min<std::int64_t>((t / tx + 1) * TileMask::kSide, h) - 1;
        bad.set(y * w + x, Rgba32f{std::numeric_limits<float>::quiet_NaN(), 0, 0, 0});
        in_active += tiles[static_cast<std::size_t>(t)] != 0;
      }
      EXPECT_EQ(cuda_emulation::count_nonfinite(fmt, bad.view().color(), w, h, tiles.data()),
                in_active)
          << w << "x" << h;
      EXPECT_EQ(cuda_emulation::count_nonfinite(fmt, bad.view().color(), w, h, nullptr),
                static_cast<int>(tx * ty));
      // No fragment anywhere (depth +infinity), so only the NaN makes each tile active.
      std::vector<std::uint8_t> found(static_cast<std::size_t>(tx * ty), 7);
      cuda_emulation::find_tiles(fmt, Mode::z, bad.view().color(), bad.view().depth(), w, h,
                                 found.data(), nullptr, nullptr);
      for (std::size_t t = 0; t < found.size(); ++t) EXPECT_EQ(found[t], 1) << "tile " << t;
      cuda_emulation::find_tiles(fmt, Mode::depth, nullptr, bad.view().depth(), w, h, found.data(),
                                 nullptr, nullptr);
      for (std::size_t t = 0; t < found.size(); ++t) EXPECT_EQ(found[t], 0) << "tile " << t;
    }
}

// Over mode keeps 2 to 8 ranks' values in registers when every plane is aligned for vector
// access, and takes an array of values otherwise: both give the same bytes at every rank count
// the pass takes, dense and tiled (the unaligned copies sit one pixel-struct alignment off).
TEST(OnePass, RegisterValuesEqualTheArrayAtEveryRankCount) {
  if (rank() != 0) return;
  const std::int64_t w = 45, h = 37, n = w * h;
  for (const ColorFormat fmt : test::kFormats)
    for (int P = 2; P <= kMaxPassRanks; ++P)
      for (const bool tiled : {false, true}) {
        const ImageDesc d{w, h, fmt, false};
        const std::size_t bpp = bytes_per_pixel(fmt), bytes = d.color_bytes();
        const std::size_t off = fmt == ColorFormat::rgba8 ? 1 : fmt == ColorFormat::rgba16f ? 2 : 4;
        const Plan plan = make_plan(P, resolve_k(Strategy{}, P), test::random_order(P, 9u + P), n);
        const PlanProgram prog = plan_program(plan);
        std::vector<Image> in;
        std::vector<std::vector<std::byte>> shifted;
        std::vector<std::vector<std::uint8_t>> tiles;
        std::vector<BlendSource> a, b;
        std::vector<const std::uint8_t*> t;
        for (int r = 0; r < P; ++r) {
          in.push_back(input_of(d, ImageSpec{content_of(r), 5u + static_cast<unsigned>(P)}, r));
          shifted.emplace_back(bytes + off);
          std::memcpy(shifted.back().data() + off, in.back().view().color(), bytes);
          tiles.push_back(test::tile_flags(w, h, 13u + static_cast<unsigned>(P), r));
        }
        for (int r = 0; r < P; ++r) {
          const auto ri = static_cast<std::size_t>(r);
          a.push_back(BlendSource{in[ri].view().color(), nullptr});
          b.push_back(BlendSource{shifted[ri].data() + off, nullptr});
          t.push_back(tiles[ri].data());
        }
        Image got(d);
        std::vector<std::byte> want(bytes + off);
        cuda_emulation::plan_pass(fmt, Mode::over, prog, a.data(), got.view().color(), nullptr, n,
                                  tiled ? t.data() : nullptr, w);
        cuda_emulation::plan_pass(fmt, Mode::over, prog, b.data(), want.data() + off, nullptr, n,
                                  tiled ? t.data() : nullptr, w);
        EXPECT_EQ(0, std::memcmp(got.view().color(), want.data() + off, bytes))
            << to_string(fmt) << " " << P << " ranks" << (tiled ? " tiled" : "") << " (bpp " << bpp
            << ")";
      }
}

// The program's shape: segments tile the image, each has P - 1 blends, and every rank but the
// result's holder is blended in exactly once (so no rank's pixel is lost or counted twice).
TEST(OnePass, ProgramBlendsEveryRankOnce) {
  if (rank() != 0) return;
  for (int P = 1; P <= 16; ++P)
    for (const Strategy& s : test::strategies_with_root(P))
      for (const std::int64_t n : {std::int64_t{1}, std::int64_t{P}, std::int64_t{1000003}}) {
        const Plan plan = plan_for(s, P, test::random_order(P, 3u + P), n, P / 2);
        const PlanProgram prog = plan_program(plan);
        ASSERT_FALSE(prog.segments.empty());
        std::int64_t at = 0;
        for (const PlanProgram::Segment& seg : prog.segments) {
          EXPECT_EQ(seg.pixels.begin, at);
          EXPECT_FALSE(seg.pixels.empty());
          at = seg.pixels.end;
          ASSERT_EQ(static_cast<int>(seg.blends.size()), P - 1) << P << " " << s.to_string();
          std::vector<int> used(static_cast<std::size_t>(P), 0);
          for (const PlanProgram::Blend& b : seg.blends) ++used[static_cast<std::size_t>(b.from)];
          for (int r = 0; r < P; ++r)
            EXPECT_EQ(used[static_cast<std::size_t>(r)], r == seg.result ? 0 : 1)
                << P << " " << s.to_string() << " rank " << r;
        }
        EXPECT_EQ(at, n);
      }
}

}  // namespace
}  // namespace numacomp
