// Bad input under mpirun (registered at P = 1, 2, 3, 4): every rank throws a numacomp::Error with
// the same message (gathered and compared), nobody hangs, the input is never modified, and the
// output is not written when a frame is rejected. A compositor that rejected a frame still works.
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"
#include "transport/progress.hpp"

namespace numacomp {
namespace {

using test::Content;
using test::ImageSpec;

using test::rank;
using test::ranks;
using test::world;
int last() {
  return ranks() - 1;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// Runs `f` on every rank; it must throw numacomp::Error everywhere, with one message. Returns it.
std::string expect_same_error(const std::string& what, const std::function<void()>& f) {
  std::string mine;
  bool threw_error = false;
  try {
    f();
    mine = "<no exception>";
  } catch (const Error& e) {
    threw_error = true;
    mine = e.what();
  } catch (const std::exception& e) {
    mine = std::string("<not a numacomp::Error> ") + e.what();
  }
  EXPECT_TRUE(threw_error) << what << ": rank " << rank() << " got " << mine;
  EXPECT_FALSE(mine.empty()) << what << ": empty message";
  const std::vector<std::string> all = test::allgather_strings(world(), mine);
  for (int r = 0; r < ranks(); ++r)
    EXPECT_EQ(all[r], all[0]) << what << ": rank " << r << " and rank 0 report different errors";
  return mine;
}

void expect_mentions(const std::string& msg, const std::string& word) {
  EXPECT_NE(lower(msg).find(lower(word)), std::string::npos)
      << "the message should mention '" << word << "': " << msg;
}

CompositeOptions z_options() {
  CompositeOptions o;
  o.mode = Mode::z;
  o.precision = ColorFormat::rgba32f;
  return o;
}

// --- setup errors
// ------------------------------------------------------------------------------------
TEST(Errors, MismatchedImageSizeAcrossRanks) {
  const std::int64_t w = 8 + (ranks() > 1 && rank() == last() ? 1 : 0);
  const std::int64_t h = ranks() > 1 ? 6 : -6;  // one rank: a negative size is the bad input
  expect_same_error("image size", [&] { Compositor c(world(), w, h, z_options()); });
}

TEST(Errors, MismatchedOptionsAcrossRanks) {
  if (ranks() == 1) GTEST_SKIP() << "needs two ranks to disagree";
  CompositeOptions o = z_options();
  if (rank() == last()) o.mode = Mode::over;
  expect_same_error("mode", [&] { Compositor c(world(), 8, 6, o); });
  o = z_options();
  if (rank() == 0) o.precision = ColorFormat::rgba8;
  expect_same_error("precision", [&] { Compositor c(world(), 8, 6, o); });
  o = z_options();
  o.order = identity_order(ranks());
  if (rank() == last()) std::swap(o.order[0], o.order[1]);  // a valid order, but not rank 0's
  expect_same_error("order", [&] { Compositor c(world(), 8, 6, o); });
  o = z_options();
  if (rank() == 0) o.root = last();
  expect_same_error("root", [&] { Compositor c(world(), 8, 6, o); });
  o = z_options();
  if (rank() == last()) o.strategy = Strategy{Strategy::Kind::direct, {}};
  if (rank() != last()) o.strategy = Strategy{Strategy::Kind::bswap, {}};
  if (ranks() > 2) expect_same_error("strategy", [&] { Compositor c(world(), 8, 6, o); });
}

TEST(Errors, InvalidKVector) {
  const int P = ranks();
  CompositeOptions o = z_options();
  o.strategy = Strategy{Strategy::Kind::radixk, {3, 3}};
  const std::string msg = expect_same_error("radixk:3,3", [&] { Compositor c(world(), 8, 6, o); });
  expect_mentions(msg, "9");
  expect_mentions(msg, std::to_string(P));
  o.strategy = Strategy{Strategy::Kind::radixk, {1, P}};
  expect_same_error("k with a 1", [&] { Compositor c(world(), 8, 6, o); });
  o.strategy = Strategy{Strategy::Kind::radixk, {-P}};
  expect_same_error("negative k", [&] { Compositor c(world(), 8, 6, o); });
  // Only one rank asks for an invalid vector: still the same error everywhere.
  o.strategy = rank() == last() ? Strategy{Strategy::Kind::radixk, {0}} : Strategy{};
  expect_same_error("one rank's k", [&] { Compositor c(world(), 8, 6, o); });
}

TEST(Errors, BadOrder) {
  CompositeOptions o = z_options();
  o.order = std::vector<int>(static_cast<std::size_t>(ranks()), 0);
  if (ranks() > 1) {
    const std::string m = expect_same_error("duplicates", [&] { Compositor c(world(), 8, 6, o); });
    expect_mentions(m, "order");
  }
  o.order = identity_order(ranks() + 1);
  expect_mentions(expect_same_error("too long", [&] { Compositor c(world(), 8, 6, o); }), "order");
  o.order = identity_order(ranks());
  o.order.back() = ranks();  // out of range
  expect_same_error("out of range", [&] { Compositor c(world(), 8, 6, o); });
  o.order = rank() == last() ? std::vector<int>{-1} : std::vector<int>{};
  expect_same_error("one rank's order", [&] { Compositor c(world(), 8, 6, o); });
}

TEST(Errors, RootOutOfRange) {
  for (int root : {ranks(), -1, 1000}) {
    CompositeOptions o = z_options();
    o.root = root;
    const std::string m =
        expect_same_error("root " + std::to_string(root), [&] { Compositor c(world(), 8, 6, o); });
    expect_mentions(m, "root");
  }
  CompositeOptions o = z_options();
  o.root = rank() == last() ? ranks() : 0;  // bad on one rank only
  expect_same_error("one rank's root", [&] { Compositor c(world(), 8, 6, o); });
}

TEST(Errors, UnknownTransport) {
  CompositeOptions o = z_options();
  o.transport = "carrier-pigeon";
  expect_mentions(expect_same_error("transport", [&] { Compositor c(world(), 8, 6, o); }),
                  "carrier-pigeon");
}

// --- frame errors --------------------------------------------------------------------------------
constexpr std::uint8_t kSentinel = 0x5c;
constexpr std::int64_t W = 6, H = 5;

struct Frame {
  Image input, input_copy, output;
  ImageView out_view;
};

// A valid frame for this rank of a W x H z-mode (or over-mode) composite with the given options.
Frame good_frame(const CompositeOptions& o, std::uint64_t seed) {
  Frame f;
  f.input = test::make_image({W, H, ColorFormat::rgba32f, true}, {Content::ties, seed}, rank());
  f.input_copy = f.input;
  if (!o.gather || rank() == o.root) {
    f.output = Image({W, H, ColorFormat::rgba32f, o.mode == Mode::z});
    test::fill_bytes(f.output.view(), kSentinel);
    f.out_view = f.output.view();
  }
  return f;
}

// After a rejected frame: the input is intact, the output untouched, and the compositor still
// composites a valid frame correctly.
void expect_intact_and_usable(Compositor& c, const Frame& bad, const CompositeOptions& o) {
  EXPECT_TRUE(test::same_bytes(bad.input, bad.input_copy, {0, bad.input.desc().pixels()}))
      << "the input was modified by a rejected frame";
  if (!bad.out_view.empty()) {
    EXPECT_TRUE(test::all_bytes(bad.out_view, {0, bad.out_view.desc().pixels()}, kSentinel))
        << "the output was written by a rejected frame";
  }
  Frame f = good_frame(o, 77);
  std::vector<Image> all;
  for (int r = 0; r < ranks(); ++r)
    all.push_back(test::make_image({W, H, ColorFormat::rgba32f, true}, {Content::ties, 77}, r));
  const ReferenceImage ref = reference_composite(test::views(all), o.mode, o.order, o.precision);
  try {
    c.composite(f.input, f.out_view);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "the compositor failed after a rejected frame: " << e.what();
    return;
  }
  EXPECT_TRUE(test::same_bytes(f.input, f.input_copy, {0, W * H})) << "the input was modified";
  if (!f.out_view.empty()) {
    const Range r = o.gather ? Range{0, W * H} : c.owned();
    EXPECT_TRUE(test::matches_reference(f.out_view, ref, r, o.mode, o.precision, ranks()));
  }
}

TEST(Errors, InputOfWrongSizeOnOneRank) {
  for (bool gather : {true, false}) {
    CompositeOptions o = z_options();
    o.gather = gather;
    o.root = last();
    Compositor c(world(), W, H, o);
    Frame f = good_frame(o, 1);
    if (rank() == last())
      f.input = test::make_image({W - 1, H, ColorFormat::rgba32f, true}, {Content::ties, 1}, 0);
    f.input_copy = f.input;
    const std::string m =
        expect_same_error("input size", [&] { c.composite(f.input, f.out_view); });
    expect_mentions(m, std::to_string(W - 1) + "x" + std::to_string(H));
    expect_intact_and_usable(c, f, o);
  }
}

TEST(Errors, MissingDepthInZMode) {
  CompositeOptions o = z_options();
  Compositor c(world(), W, H, o);
  Frame f = good_frame(o, 2);
  if (rank() == last()) {
    f.input = test::make_image({W, H, ColorFormat::rgba32f, false}, {Content::ties, 2}, 0);
    f.input_copy = f.input;
  }
  expect_mentions(expect_same_error("missing depth", [&] { c.composite(f.input, f.out_view); }),
                  "depth");
  expect_intact_and_usable(c, f, o);
  // A view that claims depth but has no depth buffer.
  Frame g = good_frame(o, 3);
  const ConstImageView lying = rank() == 0
                                   ? ConstImageView(g.input.desc(), g.input.view().color(), nullptr)
                                   : ConstImageView(g.input.view());
  expect_same_error("null depth", [&] { c.composite(lying, g.out_view); });
  expect_intact_and_usable(c, g, o);
}

TEST(Errors, OutputOfWrongSizeOnRoot) {
  for (int root : {0, last()}) {
    CompositeOptions o = z_options();
    o.root = root;
    Compositor c(world(), W, H, o);
    Frame f = good_frame(o, 4);
    if (rank() == root) {
      f.output = Image({W, H + 1, ColorFormat::rgba32f, true});
      test::fill_bytes(f.output.view(), kSentinel);
      f.out_view = f.output.view();
    }
    expect_same_error("output size", [&] { c.composite(f.input, f.out_view); });
    expect_intact_and_usable(c, f, o);
    // No output at all on the root.
    Frame g = good_frame(o, 5);
    expect_same_error("no output on root",
                      [&] { c.composite(g.input, rank() == root ? ImageView() : g.out_view); });
    expect_intact_and_usable(c, g, o);
  }
}

TEST(Errors, OutputOfWrongSizeWhenDistributed) {
  CompositeOptions o = z_options();
  o.mode = Mode::over;
  o.gather = false;
  o.precision = ColorFormat::rgba16f;
  Compositor c(world(), W, H, o);
  Frame f = good_frame(o, 6);
  if (rank() == last()) {
    f.output = Image({W * H, 1, ColorFormat::rgba32f, false});  // same pixel count, wrong shape
    test::fill_bytes(f.output.view(), kSentinel);
    f.out_view = f.output.view();
  }
  expect_same_error("distributed output", [&] { c.composite(f.input, f.out_view); });
  expect_intact_and_usable(c, f, o);
}

// Errors at several frames in a row, interleaved with good frames: no state leaks between them.
// The root plan among ranks that map each other loads without an agreement of its own (only the
// root waits on peers): a NaN in any rank's input, the root's or another's, still fails the frame
// on every rank with one message before the root writes any output, and the frames after it
// composite correctly, in both modes and with the root first or last.
TEST(Errors, RootPlanLoadFailsOnEveryRank) {
  const std::int64_t w = 23, h = 9, n = w * h;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  int cases = 0;
  for (const Mode mode : {Mode::z, Mode::over})
    for (const int root : {0, last()}) {
      CompositeOptions o;
      o.mode = mode;
      o.precision = ColorFormat::rgba32f;
      o.root = root;
      o.strategy = Strategy{Strategy::Kind::root, {}};
      Compositor comp(world(), w, h, o);
      EXPECT_EQ(comp.plan().onto_root(), ranks() > 1);
      const ImageDesc d{w, h, ColorFormat::rgba32f, mode == Mode::z};
      const std::vector<Image> in = test::make_images(d, ranks(), [&](int r) {
        return ImageSpec{Content::translucent, static_cast<std::uint64_t>(60 + r + 7 * cases)};
      });
      const ReferenceImage ref =
          reference_composite(test::views(in), mode, {}, ColorFormat::rgba32f);
      Image out(d);
      for (int frame = 0; frame < 4; ++frame) {
        // Frames 1 and 2 fail: the root's input, then the next rank's (the root's again with one).
        const int bad = frame == 1 ? root : frame == 2 ? (root + 1) % ranks() : -1;
        Image mine = in[static_cast<std::size_t>(rank())];
        if (rank() == bad) mine.view().pixels<float>()[4 * ((5 * frame) % n) + 1] = nan;
        test::fill_bytes(out.view(), 0xa5);
        const ImageView ov = rank() == root ? out.view() : ImageView{};
        const std::string what = std::string(to_string(mode)) + " root " + std::to_string(root) +
                                 " frame " + std::to_string(frame);
        if (bad >= 0) {
          const std::string msg = expect_same_error(what, [&] { comp.composite(mine, ov); });
          expect_mentions(msg, "rank " + std::to_string(bad) + ":");
          expect_mentions(msg, "NaN");
          if (rank() == root) {
            EXPECT_TRUE(test::all_bytes(out.view(), {0, n}, 0xa5))
                << what << ": output written despite the error";
          }
        } else {
          comp.composite(mine, ov);
          if (rank() == root) {
            EXPECT_TRUE(test::matches_reference(out.view(), ref, {0, n}, mode, ColorFormat::rgba32f,
                                                ranks()))
                << what;
          }
        }
      }
      ++cases;
    }
}

// Compositor::abstain: a rank that takes part in a frame without compositing makes the frame fail
// on every rank with its reason (or a lower rank's own error), writes no output, and leaves the
// Compositor usable; with every plan's way of loading (the root plan, which has no load agreement
// among mapped ranks, and the rounds), over shared memory and over messages.
TEST(Errors, AbstainingRankFailsTheFrameOnEveryRank) {
  const std::int64_t w = 19, h = 7, n = w * h;
  int cases = 0;
  for (const char* transport : {"shm", "mpi"})
    for (const Strategy::Kind kind : {Strategy::Kind::root, Strategy::Kind::bswap})
      for (const int root : {0, last()}) {
        CompositeOptions o;
        o.mode = Mode::z;
        o.precision = ColorFormat::rgba8;
        o.root = root;
        o.transport = transport;
        o.strategy = Strategy{kind, {}};
        Compositor comp(world(), w, h, o);
        const ImageDesc d{w, h, ColorFormat::rgba8, true};
        const std::vector<Image> in = test::make_images(d, ranks(), [&](int r) {
          return ImageSpec{Content::opaque, static_cast<std::uint64_t>(90 + r + 5 * cases)};
        });
        const ReferenceImage ref = reference_composite(test::views(in), Mode::z, {}, o.precision);
        Image out(d);
        const std::string reason = "this rank abstains";
        for (int frame = 0; frame < 5; ++frame) {
          // Frame 1: the last rank abstains; frame 3: every rank, so rank 0's reason is the one.
          const bool abstains = (frame == 1 && rank() == last()) || frame == 3;
          test::fill_bytes(out.view(), 0xa5);
          const ImageView ov = rank() == root ? out.view() : ImageView{};
          const std::string what =
              std::string(transport) + (kind == Strategy::Kind::root ? " root plan" : " bswap") +
              " root " + std::to_string(root) + " frame " + std::to_string(frame);
          if (frame == 1 || frame == 3) {
            const std::string msg = expect_same_error(what, [&] {
              if (abstains)
                comp.abstain(reason);
              else
                comp.composite(in[static_cast<std::size_t>(rank())], ov);
            });
            expect_mentions(msg, "rank " + std::to_string(frame == 1 ? last() : 0) + ": " + reason);
            if (rank() == root) {
              EXPECT_TRUE(test::all_bytes(out.view(), {0, n}, 0xa5))
                  << what << ": output written despite the error";
            }
          } else {
            comp.composite(in[static_cast<std::size_t>(rank())], ov);
            if (rank() == root) {
              EXPECT_TRUE(
                  test::matches_reference(out.view(), ref, {0, n}, Mode::z, o.precision, ranks()))
                  << what;
            }
          }
        }
        ++cases;
      }
}

// The working range of rank r's first blend in plan p (where checks in the first blend check its
// own pixels): the fold's whole image, its first round's piece, or nothing.
Range first_blend_of(const Plan& p, int r) {
  const RankPlan& me = p.rank[static_cast<std::size_t>(r)];
  if (me.fold == RankPlan::Fold::receive) return {0, p.pixels};
  if (me.fold == RankPlan::Fold::send || me.rounds.empty()) return {};
  const Round& rd = me.rounds.front();
  return rd.pieces[static_cast<std::size_t>(rd.position)];
}

// Checks in the first blend (CompositeOptions::check_in_first_blend 0) fail a frame as checks in
// the load do (-1): the same message on every rank, naming the same ranks and pixel, no output
// written, the input intact, and the next frame composites correctly. Broken promises in a rank's
// own first-blend pixels and in the pixels it sends, on one rank and on two at once (the lower
// rank's own pixels and the higher one's sent ones, and the reverse); over with the identity,
// rgba16f and rgba8 wires (which check in the first blend) and z (which checks in the load either
// way); in an opaque z scene, a translucent fragment in each part, where the first in the input's
// order is the one named.
TEST(Errors, ChecksInTheFirstBlendFailAsTheLoadsDo) {
  const std::int64_t w = 37, h = 23, n = w * h;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  int cases = 0;
  for (const Mode mode : {Mode::z, Mode::over})
    for (const char* strategy : {"bswap", "direct"})
      for (const int opaque_or_wire : {0, 1, 2}) {
        // z: translucent, then opaque (the opaque promise is z mode's); over: the identity wire,
        // then rgba16f and rgba8 wire colour
        if (mode == Mode::z && opaque_or_wire == 2) continue;
        const bool opaque = mode == Mode::z && opaque_or_wire == 1;
        CompositeOptions o;
        if (mode == Mode::over && opaque_or_wire > 0)
          o.wire_color = opaque_or_wire == 1 ? ColorFormat::rgba16f : ColorFormat::rgba8;
        o.mode = mode;
        o.precision = ColorFormat::rgba32f;
        o.transport = "shm";
        o.strategy = Strategy::parse(strategy);
        o.root = last();
        o.opaque = opaque;
        const ImageDesc d{w, h, ColorFormat::rgba32f, mode == Mode::z};
        const std::vector<Image> in = test::make_images(d, ranks(), [&](int r) {
          return ImageSpec{opaque ? Content::opaque : Content::translucent,
                           static_cast<std::uint64_t>(40 + r + 3 * cases)};
        });
        const ReferenceImage ref = reference_composite(test::views(in), mode, {}, o.precision);
        std::vector<std::string> messages[2];
        for (int which = 0; which < 2; ++which) {
          o.check_in_first_blend = which == 0 ? -1 : 0;
          Compositor comp(world(), w, h, o);
          const Range own = first_blend_of(comp.plan(), rank());
          // A pixel of this rank's first blend, and one it sends (outside that range).
          const std::int64_t mine = own.empty() ? -1 : (own.begin + own.end) / 2;
          const std::int64_t sent = own.begin > 0 ? own.begin / 2 : own.end < n ? n - 1 : -1;
          Image out(d), clean(d);
          comp.composite(in[static_cast<std::size_t>(rank())],
                         rank() == o.root ? clean.view() : ImageView{});
          for (int scenario = 0; scenario < 5; ++scenario) {
            Image bad = in[static_cast<std::size_t>(rank())];
            float* px = bad.view().pixels<float>();
            int spoiled = 0;
            auto spoil = [&](std::int64_t i) {
              if (i < 0) return;
              spoiled = 1;
              if (opaque)
                px[4 * i + 3] = 0.5f;  // a translucent fragment
              else
                px[4 * i + 1] = nan;
            };
            const bool low = rank() == 0, high = rank() == last();
            if (scenario == 0 && low) spoil(mine);
            if (scenario == 1 && high) spoil(sent);
            if (scenario == 2 && low) spoil(mine);
            if (scenario == 2 && high) spoil(sent);
            if (scenario == 3 && low) spoil(sent);
            if (scenario == 3 && high) spoil(mine);
            if (scenario == 4) {
              spoil(mine);
              spoil(sent);
            }
            const Image copy = bad;
            test::fill_bytes(out.view(), 0xa5);
            const ImageView ov = rank() == o.root ? out.view() : ImageView{};
            const std::string what =
                std::string(to_string(mode)) + " " + strategy + (opaque ? " opaque" : "") +
                (o.wire_color ? " wire " + std::string(to_string(*o.wire_color)) : "") +
                " checks in " + (which == 0 ? "the load" : "the first blend") + " scenario " +
                std::to_string(scenario);
            MPI_Allreduce(MPI_IN_PLACE, &spoiled, 1, MPI_INT, MPI_MAX, world());
            if (!spoiled) continue;
            messages[which].push_back(expect_same_error(what, [&] { comp.composite(bad, ov); }));
            EXPECT_TRUE(test::same_bytes(bad.view(), copy.view(), {0, n})) << what;
            if (rank() == o.root) {
              EXPECT_TRUE(test::all_bytes(out.view(), {0, n}, 0xa5))
                  << what << ": output written despite the error";
            }
            comp.composite(in[static_cast<std::size_t>(rank())], ov);
            if (rank() == o.root && !o.wire_color) {
              EXPECT_TRUE(
                  test::matches_reference(out.view(), ref, {0, n}, mode, o.precision, ranks()))
                  << what << ": the frame after the error";
            }
            if (rank() == o.root &&
                o.wire_color) {  // (the reference's tolerance is not the wire's)
              EXPECT_TRUE(test::same_bytes(out.view(), clean.view(), {0, n}))
                  << what << ": the frame after the error";
            }
          }
        }
        EXPECT_EQ(messages[0], messages[1]);
        ++cases;
      }
}

TEST(Errors, RepeatedRejectionsNeverHang) {
  CompositeOptions o = z_options();
  o.mode = Mode::over;
  o.order = test::random_order(ranks(), 12);
  Compositor c(world(), W, H, o);
  for (int i = 0; i < 3; ++i) {
    Frame f = good_frame(o, 10 + i);
    const int bad_rank = i % ranks();
    if (rank() == bad_rank)
      f.input = test::make_image({W, H + 2, ColorFormat::rgba8, false}, {Content::opaque, 1}, 0);
    f.input_copy = f.input;
    expect_same_error("frame " + std::to_string(i), [&] { c.composite(f.input, f.out_view); });
    expect_intact_and_usable(c, f, o);
  }
}

// The memory transports' progress counters: a rank that gives up on a frame (ProgressFlags::fail,
// which the device engine calls on an error) releases the ranks waiting for it at once, with
// PeerFailed, instead of leaving them to their timeout; its next publish makes it usable again.
TEST(Errors, ProgressWaitersStopAtOnceWhenThePeerFails) {
  MPI_Comm host;
  MPI_Comm_split_type(world(), MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &host);
  const int me = test::comm_rank(host), n = test::comm_size(host);
  {
    ProgressFlags flags(host, 60);
    if (n > 1) {
      const double t0 = MPI_Wtime();
      if (me == n - 1) flags.fail();
      if (me == 0) {
        EXPECT_THROW(flags.await(n - 1, 5, host, 0, n - 1), PeerFailed);
        EXPECT_LT(MPI_Wtime() - t0, 30.0) << "the waiter ran into its timeout";
      }
      MPI_Barrier(host);
      // As in the device engine: the failed rank publishes an ordinary stage, and only after a
      // barrier does anybody wait on it again.
      if (me == n - 1) flags.publish(7);
      MPI_Barrier(host);
      if (me == 0) {
        EXPECT_NO_THROW(flags.await(n - 1, 7, host, 0, n - 1));
      }
    }
    MPI_Barrier(host);
  }
  MPI_Comm_free(&host);
}

// The agreements' reduction through shared memory gives the maxima, reduction after reduction
// with nothing else between them (its two buffers a rank: a rank that runs ahead must not
// overwrite values a slower one still reads; ranks sleep at random so that some run ahead; every
// rank's values are a function of reduction, rank and index, so each knows the maxima itself),
// and the same error on every rank as the MPI path.
TEST(Errors, HostReductionEqualsAllreduce) {
  std::unique_ptr<HostMax> hm = HostMax::create(world(), 1, 9);
  if (ranks() == 1) {
    EXPECT_EQ(hm, nullptr);
    return;
  }
  ASSERT_NE(hm, nullptr);  // the tests' ranks share one host
  auto value = [](int i, int r, std::size_t j) {
    std::uint64_t h = (static_cast<std::uint64_t>(i) * 131 + static_cast<std::uint64_t>(r)) * 977 +
                      j * 0x9E3779B97F4A7C15ull;
    h ^= h >> 29;
    h *= 0xBF58476D1CE4E5B9ull;
    h ^= h >> 32;
    return static_cast<int>(h % 2001) - 1000;
  };
  test::Rng rng(77 + static_cast<std::uint64_t>(rank()));
  int wrong = 0;
  for (int i = 0; i < 400; ++i) {
    const std::size_t n = 1 + static_cast<std::size_t>(i % 9);
    std::vector<int> v(n), want(n, -1000);
    for (std::size_t j = 0; j < n; ++j) {
      v[j] = value(i, rank(), j);
      for (int r = 0; r < ranks(); ++r) want[j] = std::max(want[j], value(i, r, j));
    }
    if (rng.next() % 4 == 0) std::this_thread::sleep_for(std::chrono::microseconds(200));
    hm->max(v);
    if (v != want && wrong++ == 0) ADD_FAILURE() << "reduction " << i << " on rank " << rank();
  }
  EXPECT_EQ(wrong, 0);
  for (int bad = 0; bad < ranks(); ++bad) {
    int values[2] = {rank(), -rank()};
    const std::string got = expect_same_error("rank " + std::to_string(bad) + " fails", [&] {
      agree_on_error(world(), rank() == bad ? "broken input" : "", values, hm.get());
    });
    EXPECT_EQ(got, "rank " + std::to_string(bad) + ": broken input");
    int ok[2] = {rank(), -rank()};
    EXPECT_NO_THROW(agree_on_error(world(), "", ok, hm.get()));
    EXPECT_EQ(ok[0], last());
    EXPECT_EQ(ok[1], 0);
  }
  std::vector<int> too_many(10, 0);
  EXPECT_THROW(hm->max(too_many), Error);
}

}  // namespace
}  // namespace numacomp
