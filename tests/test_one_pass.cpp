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

#include <cstring>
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

TEST(OnePass, EmulatedPassEqualsTheCompositor) {
  const int P = ranks();
  int cases = 0;
  for (const Mode mode : {Mode::z, Mode::over, Mode::depth})
    for (const ColorFormat fmt : test::kFormats)
      for (const Strategy& strategy : test::strategies_for(P))
        for (const bool shuffled : {false, true})
          for (const auto& [w, h] : {std::pair<int, int>{1, 1}, {7, 5}, {33, 17}}) {
            const Content content = (cases % 3 == 0)   ? Content::sparse
                                    : (cases % 3 == 1) ? Content::ties
                                                       : Content::translucent;
            ++cases;
            CompositeOptions o;
            o.mode = mode;
            o.precision = fmt;
            o.strategy = strategy;
            o.order = shuffled ? test::random_order(P, 7u + static_cast<unsigned>(cases))
                               : std::vector<int>{};
            o.root = (cases * 5) % P;
            o.transport = "mpi";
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
            if (mode == Mode::depth) {
              EXPECT_EQ(0,
                        std::memcmp(got.view().depth(), out.view().depth(), out_desc.depth_bytes()))
                  << what;
            } else {
              EXPECT_TRUE(test::same_bytes(got.view(), out.view(), Range{0, out_desc.pixels()}))
                  << what << ": "
                  << test::first_difference(got.view(), out.view(), Range{0, out_desc.pixels()});
            }
          }
  EXPECT_GT(cases, 0);
}

// The program's shape: segments tile the image, each has P - 1 blends, and every rank but the
// result's holder is blended in exactly once (so no rank's pixel is lost or counted twice).
TEST(OnePass, ProgramBlendsEveryRankOnce) {
  if (rank() != 0) return;
  for (int P = 1; P <= 16; ++P)
    for (const Strategy& s : test::strategies_for(P))
      for (const std::int64_t n : {std::int64_t{1}, std::int64_t{P}, std::int64_t{1000003}}) {
        const Plan plan = make_plan(P, resolve_k(s, P), test::random_order(P, 3u + P), n);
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
