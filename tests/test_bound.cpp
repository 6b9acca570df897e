// The memory-traffic model (collectives/bound.hpp) in one process: byte counts derived by hand
// for small plans, sparse against dense, and a closed form over many k-vectors.
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <vector>

#include "collectives/bound.hpp"
#include "runtime/error.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

// z mode at rgba32f: 16 bytes of colour and 4 of depth, in the input, on the wire and out.
TrafficOptions z32(Encoding e = Encoding::dense) {
  TrafficOptions o;
  o.wire =
      WireFormat::of(Mode::z, ColorFormat::rgba32f, ColorFormat::rgba32f, true, DepthWire::f32);
  o.encoding = e;
  return o;
}

// r's byte counts, phase by phase (load, blend, gather; read then written), to compare at once.
using Phases = std::array<std::uint64_t, 6>;
Phases phases(const RankTraffic& r) {
  return {r.input_read,    r.load_written, r.blend_read,
          r.blend_written, r.gather_read,  r.gather_written};
}

TEST(Bound, OneRank) {
  // Read the input, write the working image, read the result, write the output: 100 pixels of
  // 20 bytes each time.
  const FrameTraffic t = frame_traffic(make_plan(1, {}, {}, 100), {1.0}, z32());
  ASSERT_EQ(t.rank.size(), 1u);
  EXPECT_EQ(phases(t.rank[0]), (Phases{2000, 2000, 0, 0, 2000, 2000}));
  EXPECT_EQ(t.total(), 8000u);
  EXPECT_EQ(t.max_rank(), 8000u);
}

TEST(Bound, Rgba8InputReadsTheColourOfFragmentsOnly) {
  // rgba8 colour holds no NaN to check, so the load reads the depth of all 100 pixels (4 bytes)
  // and the colour (4 bytes) of the 30 fragments; a float input is read whole.
  TrafficOptions o = z32();
  o.input_color = ColorFormat::rgba8;
  const FrameTraffic t = frame_traffic(make_plan(1, {}, {}, 100), {0.3}, o);
  EXPECT_EQ(t.rank[0].input_read, 400u + 30u * 4u);
  EXPECT_EQ(frame_traffic(make_plan(1, {}, {}, 100), {0.3}, z32()).rank[0].input_read, 2000u);
}

TEST(Bound, LentFramebufferIsNotWrittenByTheLoad) {
  TrafficOptions o = z32();
  o.lent = true;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {1.0, 1.0}, o);
  for (const RankTraffic& r : t.rank) {
    EXPECT_EQ(r.input_read, 2000u);
    EXPECT_EQ(r.load_written, 0u);
  }
}

TEST(Bound, LentResultGathersOnEveryHolder) {
  // As TwoRanksBinarySwapDense, but each rank reads its own 50-pixel result (1000 bytes) and
  // writes it into the root's output (1000 bytes) itself: the same total, half on each rank.
  TrafficOptions o = z32();
  o.lent_result = true;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {0.3, 0.7}, o);
  for (const RankTraffic& r : t.rank) {
    EXPECT_EQ(r.gather_read, 1000u);
    EXPECT_EQ(r.gather_written, 1000u);
  }
  EXPECT_EQ(t.total(), 18000u);
  EXPECT_EQ(t.max_rank(), 9000u);
}

TEST(Bound, TwoRanksBinarySwapDense) {
  // Each rank keeps 50 pixels: it reads its own 50 and its partner's 50 (20 bytes each) and
  // writes its 50. The root (rank 0) then reads both results and writes the 100-pixel output.
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {0.3, 0.7}, z32());
  const RankTraffic &r0 = t.rank[0], &r1 = t.rank[1];
  EXPECT_EQ(phases(r0), (Phases{2000, 2000, 2000, 1000, 2000, 2000}));
  EXPECT_EQ(r0.read(), 6000u);
  EXPECT_EQ(r0.written(), 5000u);
  EXPECT_EQ(r1.touched(), 2000u + 2000u + 2000u + 1000u);
  EXPECT_EQ(r1.gather_read + r1.gather_written, 0u);
  EXPECT_EQ(t.total(), 18000u);
  EXPECT_EQ(t.max_rank(), 11000u);
}

TEST(Bound, RootElsewhereTakesTheGather) {
  TrafficOptions o = z32();
  o.root = 1;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {1.0, 1.0}, o);
  EXPECT_EQ(t.rank[0].touched(), 7000u);
  EXPECT_EQ(t.rank[1].touched(), 11000u);
}

TEST(Bound, SparseHalvesTheBlendedBytesAtHalfActive) {
  const Plan plan = make_plan(2, {2}, {}, 100);
  const FrameTraffic dense = frame_traffic(plan, {0.5, 0.5}, z32());
  const FrameTraffic sparse = frame_traffic(plan, {0.5, 0.5}, z32(Encoding::sparse));
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(sparse.rank[r].blend_read * 2, dense.rank[r].blend_read) << "rank " << r;
    EXPECT_EQ(sparse.rank[r].input_read, dense.rank[r].input_read);  // every pixel is looked at
    EXPECT_EQ(sparse.rank[r].load_written, 1000u);                   // half stored
    // The blend of two halves, independent: 3/4 of the 50 kept pixels.
    EXPECT_EQ(sparse.rank[r].blend_written, 750u);
  }
  // The root reads 3/4 of both results and still writes every output pixel.
  EXPECT_EQ(sparse.rank[0].gather_read, 1500u);
  EXPECT_EQ(sparse.rank[0].gather_written, 2000u);
}

TEST(Bound, SparseAtFullActiveIsDense) {
  const Plan plan = make_plan(4, {2, 2}, {}, 4096);
  const FrameTraffic dense = frame_traffic(plan, {1, 1, 1, 1}, z32());
  const FrameTraffic sparse = frame_traffic(plan, {1, 1, 1, 1}, z32(Encoding::sparse));
  for (int r = 0; r < 4; ++r) EXPECT_EQ(sparse.rank[r].touched(), dense.rank[r].touched());
  // Dense ignores the fractions.
  EXPECT_EQ(frame_traffic(plan, {0, 0.1, 0.2, 0}, z32()).total(), dense.total());
  // Empty images: only the input is read and the output written.
  const FrameTraffic empty = frame_traffic(plan, {0, 0, 0, 0}, z32(Encoding::sparse));
  EXPECT_EQ(empty.total(), 4u * 4096 * 20 + 4096u * 20);
}

TEST(Bound, FoldReceiverBlendsAWholeImage) {
  // 3 ranks, k = [2]: rank 1 folds into rank 0 (all 100 pixels), then ranks 0 and 2 swap halves.
  const FrameTraffic t = frame_traffic(make_plan(3, {2}, {}, 100), {1, 1, 1}, z32());
  EXPECT_EQ(t.rank[0].blend_read, 2000u + 2000u + 1000u + 1000u);
  EXPECT_EQ(t.rank[0].blend_written, 2000u + 1000u);
  EXPECT_EQ(t.rank[1].touched(), 4000u);  // load only: rank 0 reads its image in place
  EXPECT_EQ(t.rank[2].blend_read, 2000u);
  EXPECT_EQ(t.rank[2].blend_written, 1000u);
}

TEST(Bound, DepthModeDirectSend) {
  // Depth alone is read, travels and is stored (4 bytes); the output (rgba8 and depth) is written
  // whole, colour included. 4 ranks, direct send: each keeps 100 of 400 pixels and reads 3 peers.
  TrafficOptions o;
  o.wire =
      WireFormat::of(Mode::depth, ColorFormat::rgba8, ColorFormat::rgba8, true, DepthWire::f32);
  o.input_color = o.output_color = ColorFormat::rgba8;
  const FrameTraffic t = frame_traffic(make_plan(4, {4}, {}, 400), {1, 1, 1, 1}, o);
  for (int r = 0; r < 4; ++r) {
    EXPECT_EQ(t.rank[r].input_read, 1600u);
    EXPECT_EQ(t.rank[r].load_written, 1600u);
    EXPECT_EQ(t.rank[r].blend_read, 400u + 3u * 400u);
    EXPECT_EQ(t.rank[r].blend_written, 400u);
  }
  EXPECT_EQ(t.rank[0].gather_read, 1600u);
  EXPECT_EQ(t.rank[0].gather_written, 400u * 8);
}

TEST(Bound, FormatsOfEachPass) {
  // Over mode composited at rgba16f, sent as rgba8, from an rgba32f input to an rgba8 output.
  TrafficOptions o;
  o.wire =
      WireFormat::of(Mode::over, ColorFormat::rgba16f, ColorFormat::rgba8, true, DepthWire::f32);
  o.input_color = ColorFormat::rgba32f;
  o.input_depth = false;
  o.output_color = ColorFormat::rgba8;
  o.output_depth = false;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {1, 1}, o);
  EXPECT_EQ(t.rank[1].input_read, 1600u);
  EXPECT_EQ(t.rank[1].load_written, 800u);
  EXPECT_EQ(t.rank[1].blend_read, 50u * 8 + 50u * 4);
  EXPECT_EQ(t.rank[1].blend_written, 50u * 8);
  EXPECT_EQ(t.rank[0].gather_read, 100u * 4);
  EXPECT_EQ(t.rank[0].gather_written, 100u * 4);
}

TEST(Bound, ResultWithoutDepthWhenTheOutputTakesNone) {
  TrafficOptions o = z32();
  o.output_depth = false;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {1, 1}, o);
  EXPECT_EQ(t.rank[0].gather_read, 100u * 16);
  EXPECT_EQ(t.rank[0].gather_written, 100u * 16);
}

TEST(Bound, DistributedResultIsWrittenByItsHolder) {
  TrafficOptions o = z32();
  o.gather = false;
  const FrameTraffic t = frame_traffic(make_plan(2, {2}, {}, 100), {1, 1}, o);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(t.rank[r].gather_read, 1000u);
    EXPECT_EQ(t.rank[r].gather_written, 1000u);
  }
}

// Without folding, every rank of round i keeps n / (k_0 ... k_i) pixels (when that divides), so
// over all ranks the round reads k_i times that (accumulator and k_i - 1 peers) and writes it once.
TEST(Bound, DenseRoundsCloseForm) {
  const std::int64_t n = 2 * 3 * 4 * 1024;  // divisible by every product below
  for (int P : {2, 4, 6, 8, 12}) {
    for (const std::vector<int>& k : test::factorisations(P)) {
      const FrameTraffic t = frame_traffic(
          make_plan(P, k, {}, n), std::vector<double>(static_cast<std::size_t>(P), 1.0), z32());
      std::uint64_t read = 0, written = 0, want_read = 0, want_written = 0;
      for (const RankTraffic& r : t.rank) {
        read += r.blend_read;
        written += r.blend_written;
      }
      std::int64_t kept = n;
      for (int f : k) {
        kept /= f;
        want_written += static_cast<std::uint64_t>(P * kept) * 20;
        want_read += static_cast<std::uint64_t>(f * P * kept) * 20;
      }
      EXPECT_EQ(read, want_read) << test::to_string(k);
      EXPECT_EQ(written, want_written) << test::to_string(k);
    }
  }
}

TEST(Bound, RejectsBadFractions) {
  const Plan plan = make_plan(2, {2}, {}, 100);
  EXPECT_THROW(frame_traffic(plan, {1.0}, z32()), Error);
  EXPECT_THROW(frame_traffic(plan, {1.0, 1.5}, z32()), Error);
  TrafficOptions o = z32();
  o.root = 2;
  EXPECT_THROW(frame_traffic(plan, {1.0, 1.0}, o), Error);
}

TEST(Bound, LargerOfSharedAndSingleBandwidth) {
  FrameTraffic t;
  t.rank.resize(4);
  t.rank[0].input_read = 3'000'000;                              // the busiest rank: 3 MB
  for (int r = 1; r < 4; ++r) t.rank[r].input_read = 1'000'000;  // 6 MB in all
  // Separate cores (aggregate 4 x single): the busiest rank decides.
  Bound b = frame_bound(t, Bandwidth{1e9, 4e9});
  EXPECT_DOUBLE_EQ(b.single_ms, 3.0);
  EXPECT_DOUBLE_EQ(b.aggregate_ms, 1.5);
  EXPECT_DOUBLE_EQ(b.ms(), 3.0);
  // One shared bus (aggregate = single): all bytes at one rank's rate decide.
  b = frame_bound(t, Bandwidth{1e9, 1e9});
  EXPECT_DOUBLE_EQ(b.ms(), 6.0);
  EXPECT_DOUBLE_EQ(frame_bound(t, Bandwidth{}).ms(), 0.0);
}

}  // namespace
}  // namespace numacomp
