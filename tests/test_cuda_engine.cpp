// The Compositor on GPU images (CompositeOptions::device = gpu) under mpirun (registered at P = 1,
// 2, 3, 4; on a one-GPU machine every rank shares the GPU, which is how CUDA IPC is tested there):
// every strategy valid for P, both modes, every precision, several sizes, orders, roots, input and
// output formats, outputs in host and in device memory, gathered and distributed, over CUDA IPC,
// over host staging ("mpi") and mixed (two virtual hosts). Each result must equal the CPU
// Compositor's bit for bit (the device backend runs the same plan with the same roundings in the
// same order) and match the serial float64 reference (z mode exactly, over mode within
// test::over_tolerance, derived in test_util.hpp). Without a usable GPU every test skips.
#include <cuda_runtime_api.h>
#include <gtest/gtest.h>
#include <mpi.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "collectives/cuda/device.hpp"
#include "collectives/cuda/device_bench.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Content;
using test::ImageSpec;

using test::kFormats;
constexpr Mode kModes[] = {Mode::z, Mode::over, Mode::depth};
constexpr std::uint8_t kSentinel = 0xa5;

using test::rank;
using test::ranks;
using test::world;

// Every rank sees the same GPU state (one machine), so a skip happens on all ranks alike and no
// collective is left half-entered.
#define SKIP_WITHOUT_GPU() \
  if (!cuda_usable()) GTEST_SKIP() << "no usable GPU: " << cuda_unusable_reason()

struct Case : test::CaseBase {
  bool output_on_device = true;
  int virtual_hosts = 0;
  Content content = Content::translucent;
  std::uint64_t seed = 1;
  int frames = 2;
  bool one_pass = true;  // CompositeOptions::one_pass (ranks sharing the GPU: the root's pass)

  Case() {
    width = 61;
    height = 47;
    transport = "auto";
  }
  std::string label() const {
    std::ostringstream s;
    s << base_label() << (output_on_device ? " (device)" : " (host)") << " hosts " << virtual_hosts
      << " content " << test::to_string(content) << " seed " << seed << (one_pass ? "" : " rounds");
    return s.str();
  }
};

CompositeOptions options_of(const Case& c) {
  CompositeOptions o = c.base_options();
  o.transport = "mpi";  // the CPU reference engine; the GPU one takes the case's transport
  return o;
}

CompositeOptions gpu_options_of(const Case& c) {
  CompositeOptions o = options_of(c);
  o.device = Device::gpu;
  o.transport = c.transport;
  o.one_pass = c.one_pass;
  return o;
}

Config config_of(const Case& c) {
  Config cfg = Config::environment();
  cfg.virtual_hosts = c.virtual_hosts;
  cfg.timeout_s = 20;  // well inside the 60 s per test of scripts/gpu-check
  return cfg;
}

// Pixels moved between ranks before the gather by the plan (as in test_collectives.cpp).
std::uint64_t plan_bytes(const Plan& p, const CompositeOptions& o) {
  const std::uint64_t px = (o.mode == Mode::depth ? 0 : bytes_per_pixel(o.precision)) +
                           (o.mode != Mode::over ? sizeof(float) : 0);
  int pv = 1;
  for (int k : p.k) pv *= k;
  std::uint64_t pixels = static_cast<std::uint64_t>(p.ranks - pv) * p.pixels;
  int after = pv;
  for (int k : p.k) {
    after /= k;
    pixels += static_cast<std::uint64_t>(k - 1) * p.pixels * after;
  }
  return pixels * px;
}

// An image of `desc` whose every byte is the sentinel, on the host or the device.
struct Output {
  Image host;
  DeviceImage device;
  bool on_device = false;
  Output() = default;
  Output(const ImageDesc& d, bool dev) : host(d), on_device(dev) {
    test::fill_bytes(host.view(), kSentinel);
    if (dev) {
      device = DeviceImage(d);
      device.upload(host);
    }
  }
  ImageView view() { return on_device ? device.view() : host.view(); }
  const Image& result() {
    if (on_device) device.download(host.view());
    return host;
  }
};

// Runs `step` (work local to this rank) and tells every rank whether all ranks finished it; a rank
// whose step threw reports the exception with its rank.
template <class F>
bool local_step(const char* what, F&& step) {
  int failed = 0;
  try {
    step();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "rank " << rank() << ": " << what << " threw: " << e.what();
    failed = 1;
  }
  MPI_Allreduce(MPI_IN_PLACE, &failed, 1, MPI_INT, MPI_MAX, world());
  return failed == 0;
}

void run_case(const Case& c) {
  SCOPED_TRACE(c.label());
  const int me = rank(), P = ranks();
  // NUMACOMP_TEST_TRACE=1 (scripts/gpu-check sets it): each case is named before it runs, so a
  // run stopped at its time limit shows which one it was in.
  if (me == 0 && std::getenv("NUMACOMP_TEST_TRACE")) {
    std::fprintf(stderr, "[rank 0] case: %s\n", c.label().c_str());
    std::fflush(stderr);
  }
  const std::int64_t N = c.width * c.height;
  const CompositeOptions opts = options_of(c);
  std::unique_ptr<Compositor> cpu;
  try {
    cpu = std::make_unique<Compositor>(world(), c.width, c.height, opts);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "Compositor threw: " << e.what();
    return;
  }
  std::unique_ptr<Compositor> gpu;
  try {
    gpu = std::make_unique<Compositor>(world(), c.width, c.height, gpu_options_of(c), config_of(c));
  } catch (const std::exception& e) {
    ADD_FAILURE() << "the GPU Compositor threw: " << e.what();
    return;
  }
  ASSERT_EQ(gpu->device(), Device::gpu) << gpu->device_note();
  EXPECT_EQ(gpu->plan().to_text(), cpu->plan().to_text());
  EXPECT_EQ(gpu->owned(), cpu->owned());
  EXPECT_EQ(gpu->working_desc(), (ImageDesc{c.width, c.height, c.precision, c.mode != Mode::over}));

  const bool has_output = !c.gather || me == c.root;
  const ImageDesc in_desc{c.width, c.height, c.input, c.mode != Mode::over};
  const ImageDesc out_desc{c.width, c.height, c.output, c.output_depth};
  for (int f = 0; f < c.frames; ++f) {
    SCOPED_TRACE("frame " + std::to_string(f));
    // The test's own CUDA calls (uploads, downloads) run on one rank at a time and may fail on
    // one rank only; every rank then leaves the case at the same point (local_step), so none is
    // left waiting in a collective its peers never enter.
    std::vector<Image> inputs;
    std::optional<ReferenceImage> ref;
    std::optional<DeviceImage> din;
    Output want, got;
    if (!local_step("setting up the frame", [&] {
          // Each frame a new input, so stale pieces from the previous frame would show.
          inputs = test::make_images(in_desc, P, [&](int r) {
            ImageSpec s{c.content, c.seed * 7919 + static_cast<std::uint64_t>(f) * 104729 + 1,
                        0.25};
            // Mix contents across ranks in some frames, empty and opaque images included.
            if (f % 2 == 1) s.content = test::kAllContents[static_cast<std::size_t>(r + f) % 5];
            return s;
          });
          ref = reference_composite(test::views(inputs), c.mode, c.order, c.precision);
          din.emplace(in_desc);
          din->upload(inputs[static_cast<std::size_t>(me)]);
          if (has_output) {
            want = Output(out_desc, false);
            got = Output(out_desc, c.output_on_device);
          }
        }))
      break;
    FrameStats cs, gs;
    try {
      cs = cpu->composite(inputs[static_cast<std::size_t>(me)],
                          has_output ? want.view() : ImageView());
    } catch (const std::exception& e) {
      ADD_FAILURE() << "Compositor::composite threw: " << e.what();
      break;
    }
    try {
      gs = gpu->composite(*din, has_output ? got.view() : ImageView());
    } catch (const std::exception& e) {
      ADD_FAILURE() << "the GPU Compositor's composite threw: " << e.what();
      break;
    }
    if (!local_step("checking the result", [&] {
          if (has_output) {
            const Image& g = got.result();
            EXPECT_TRUE(test::same_bytes(g.view(), want.host.view(), {0, N}))
                << "device result differs from the CPU Compositor's: "
                << test::first_difference(g.view(), want.host.view(), {0, N}) << " (owned "
                << gpu->owned().begin << ".." << gpu->owned().end << ")";
            const Range range = c.gather ? Range{0, N} : gpu->owned();
            EXPECT_TRUE(test::matches_reference(g.view(), *ref, range, c.mode, c.precision, P));
            if (!c.gather) {
              EXPECT_TRUE(test::all_bytes(g.view(), {0, range.begin}, kSentinel))
                  << "written outside owned()";
              EXPECT_TRUE(test::all_bytes(g.view(), {range.end, N}, kSentinel))
                  << "written outside owned()";
            }
          }
          Image back(in_desc);
          din->download(back.view());
          EXPECT_TRUE(
              test::same_bytes(back.view(), inputs[static_cast<std::size_t>(me)].view(), {0, N}))
              << "the input was modified";
        }))
      break;
    // Traffic: a mapped peer counts what it reads, a staged one what it sends; either way the
    // sum over ranks is what the plan moves (the CPU engine's count), plus the gather.
    const FrameStats gt = reduce_stats(world(), gs), ct = reduce_stats(world(), cs);
    if (!c.gather) {
      EXPECT_EQ(gt.bytes_sent, plan_bytes(cpu->plan(), opts));
      EXPECT_EQ(gt.bytes_sent, ct.bytes_sent);
    } else {
      EXPECT_GE(gt.bytes_sent, plan_bytes(cpu->plan(), opts));
    }
    EXPECT_GE(gs.composite_ms, 0.0);
    EXPECT_GE(gs.gather_ms, 0.0);
  }
}

TEST(DeviceEngine, EveryStrategyModeAndFormat) {
  SKIP_WITHOUT_GPU();
  std::uint64_t seed = 1;
  for (const Strategy& s : test::strategies_for(ranks()))
    for (const Mode mode : kModes)
      for (const ColorFormat f : kFormats)
        for (const bool one_pass : {true, false}) {
          Case c;
          c.one_pass = one_pass;
          c.strategy = s;
          c.mode = mode;
          c.precision = c.input = c.output = f;
          c.output_depth = mode != Mode::over;
          c.content = test::kAllContents[seed % 5];
          c.seed = seed++;
          run_case(c);
        }
}

TEST(DeviceEngine, SizesOrdersRootsAndDistributed) {
  SKIP_WITHOUT_GPU();
  const int P = ranks();
  std::uint64_t seed = 100;
  const std::pair<std::int64_t, std::int64_t> sizes[] = {{1, 1}, {7, 3}, {2, 1}, {509, 503}};
  for (const auto& [w, h] : sizes)
    for (const Mode mode : kModes) {
      Case c;
      c.width = w;
      c.height = h;
      c.mode = mode;
      c.precision = c.input = c.output = ColorFormat::rgba16f;
      c.order = test::random_order(P, seed);
      c.root = static_cast<int>(seed % static_cast<std::uint64_t>(P));
      c.gather = seed % 2 == 0;
      c.seed = seed++;
      c.frames = w * h > 100000 ? 1 : 2;
      run_case(c);
    }
}

TEST(DeviceEngine, FormatConversionsAndOutputs) {
  SKIP_WITHOUT_GPU();
  std::uint64_t seed = 200;
  for (const ColorFormat in : kFormats)
    for (const ColorFormat out : kFormats)
      for (const Mode mode : kModes) {
        Case c;
        c.mode = mode;
        c.input = in;
        c.output = out;
        c.precision = kFormats[seed % 3];
        // over mode with depth: +infinity must be written; depth mode needs depth.
        c.output_depth = seed % 3 != 0 || mode == Mode::depth;
        c.output_on_device = seed % 2 == 0;
        c.gather = seed % 4 != 1;
        c.root = ranks() - 1;
        c.content = Content::sparse;
        c.seed = seed++;
        run_case(c);
      }
}

// The paths between ranks: all staged through host memory, half the ranks on another (virtual)
// host, CUDA IPC where it works, CUDA IPC required, shared memory with two hosts.
struct Path {
  const char* transport;
  int hosts;
};
constexpr Path kPaths[] = {{"mpi", 0}, {"auto", 2}, {"auto", 0}, {"cuda", 0}, {"shm", 2}};

// Random combinations of the dimensions above at once: mode, the precisions of input, work and
// output, output depth and memory, strategy, order, root, gather or distributed, the paths between
// ranks, one pass or rounds, contents and sizes up to some 300x300. Each case is a pure function
// of (seed, case number), both printed on failure; NUMACOMP_SOAK_CASES=N and NUMACOMP_SOAK_SEED=S
// run other or more.
TEST(DeviceEngine, RandomCombinations) {
  SKIP_WITHOUT_GPU();
  const std::vector<Strategy> strategies = test::strategies_for(ranks());
  test::soak_cases(8, 0xc0da, [&](test::Rng& rng, std::uint64_t, std::uint64_t) {
    auto pick = [&](int k) { return rng.below(k); };
    Case c;
    const bool large = pick(4) == 0;
    c.width = large ? 200 + pick(120) : 1 + pick(60);
    c.height = large ? 200 + pick(120) : 1 + pick(40);
    c.mode = kModes[pick(3)];
    c.precision = kFormats[pick(3)];
    c.input = kFormats[pick(3)];
    c.output = kFormats[pick(3)];
    c.output_depth = c.mode == Mode::depth || pick(3) != 0;
    c.output_on_device = pick(2) == 0;
    c.strategy = strategies[static_cast<std::size_t>(pick(static_cast<int>(strategies.size())))];
    c.order = pick(2) ? test::random_order(ranks(), rng.next()) : std::vector<int>{};
    c.root = pick(ranks());
    c.gather = pick(4) != 0;
    const Path& path = kPaths[pick(5)];
    c.transport = path.transport;
    c.virtual_hosts = path.hosts;
    c.one_pass = pick(2) == 0;
    c.content = test::kAllContents[pick(5)];
    c.seed = rng.next();
    c.frames = 2;
    run_case(c);
  });
}

// The same results over every path between ranks: all staged through host memory, half the ranks
// on another (virtual) host, and CUDA IPC required.
TEST(DeviceEngine, TransportsAgree) {
  SKIP_WITHOUT_GPU();
  const int P = ranks();
  std::uint64_t seed = 300;
  for (const Path& p : kPaths)
    for (const Mode mode : kModes)
      for (const Strategy& s : {Strategy::parse("auto"), Strategy::parse("direct")}) {
        Case c;
        c.transport = p.transport;
        c.virtual_hosts = p.hosts;
        c.mode = mode;
        c.strategy = s;
        c.precision = c.input = c.output = ColorFormat::rgba8;
        c.output_on_device = seed % 2 == 0;
        c.gather = seed % 3 != 0;
        c.order = test::random_order(P, seed);
        c.root = static_cast<int>((seed / 2) % static_cast<std::uint64_t>(P));
        c.content = test::kAllContents[seed % 5];
        c.seed = seed++;
        c.frames = 3;
        run_case(c);
      }
}

// The ordering contract of Compositor::composite on the GPU: the engine's work follows the caller's
// work on the default stream. Each frame's input arrives by an asynchronous copy from page-locked
// memory on stream 0 into the device image that held the previous frame's input, and composite() is
// called without synchronising; the result must still be the CPU Compositor's. (An engine on a
// non-blocking stream could blend part of the previous frame's input.)
TEST(DeviceEngine, OrderedAfterDefaultStreamWork) {
  SKIP_WITHOUT_GPU();
  const int me = rank(), P = ranks();
  const std::int64_t w = 1024, h = 768, N = w * h;
  CompositeOptions o;
  o.mode = Mode::z;
  o.precision = ColorFormat::rgba8;
  o.transport = "mpi";
  Compositor cpu(world(), w, h, o);
  {
    CompositeOptions go = o;
    go.device = Device::gpu;
    go.transport = "auto";
    Compositor gpu(world(), w, h, go);
    const ImageDesc d{w, h, ColorFormat::rgba8, true};
    DeviceImage din(d);
    DeviceImage dout(d);
    for (int f = 0; f < 4; ++f) {
      SCOPED_TRACE("frame " + std::to_string(f));
      const std::vector<Image> inputs = test::make_images(d, P, [&](int r) {
        return ImageSpec{test::kAllContents[static_cast<std::size_t>(r + f) % 5],
                         static_cast<std::uint64_t>(f) * 31 + 5, 0.5};
      });
      const Image& mine = inputs[static_cast<std::size_t>(me)];
      Image want(d), got(d);
      cpu.composite(mine, me == 0 ? want.view() : ImageView());
      if (!local_step("copying the input on stream 0", [&] {
            const ConstImageView v = mine.view();
            auto copy = [&](void* dst, const void* src, std::size_t bytes) {
              void* p = const_cast<void*>(src);
              NUMACOMP_CUDA_CHECK(cudaHostRegister(p, bytes, cudaHostRegisterDefault));
              NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(dst, src, bytes, cudaMemcpyHostToDevice, 0));
            };
            copy(din.view().color(), v.color(), d.color_bytes());
            copy(din.view().depth(), v.depth(), d.depth_bytes());
          }))
        break;
      gpu.composite(din, me == 0 ? dout.view() : ImageView());
      EXPECT_TRUE(local_step("checking the result", [&] {
        NUMACOMP_CUDA_CHECK(cudaHostUnregister(const_cast<std::byte*>(mine.view().color())));
        NUMACOMP_CUDA_CHECK(cudaHostUnregister(const_cast<float*>(mine.view().depth())));
        if (me != 0) return;
        dout.download(got.view());
        EXPECT_TRUE(test::same_bytes(got.view(), want.view(), {0, N}))
            << test::first_difference(got.view(), want.view(), {0, N});
      }));
    }
  }
}

// The lent framebuffer on the GPU: drawing the input into Compositor::framebuffer() (device
// memory, the working image peers read over CUDA IPC) gives the bytes the copied input gives, in
// every mode, with NaN depth in the framebuffer read as no fragment.
TEST(DeviceEngine, FramebufferEqualsCopiedInput) {
  SKIP_WITHOUT_GPU();
  const int me = rank(), P = ranks();
  const std::int64_t w = 67, h = 45, N = w * h;
  for (const Mode mode : kModes)
    for (const ColorFormat f : kFormats) {
      SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(f)));
      CompositeOptions o;
      o.mode = mode;
      o.precision = f;
      o.device = Device::gpu;
      Compositor copied(world(), w, h, o), lent(world(), w, h, o);
      const ImageDesc d{w, h, f, mode != Mode::over};
      const std::vector<Image> inputs = test::make_images(d, P, [&](int r) {
        return ImageSpec{test::kAllContents[static_cast<std::size_t>(r) % 5], 41, 0.4};
      });
      const Image& mine = inputs[static_cast<std::size_t>(me)];
      DeviceImage din(d);
      Image a(d), b(d);
      DeviceImage da(d), db(d);
      if (!local_step("uploading", [&] {
            din.upload(mine);
            const ImageView fb = lent.framebuffer();
            if (mode != Mode::depth)
              NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.color(), mine.view().color(), d.color_bytes(),
                                             cudaMemcpyHostToDevice));
            if (d.depth)
              NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.depth(), mine.view().depth(), d.depth_bytes(),
                                             cudaMemcpyHostToDevice));
          }))
        return;
      copied.composite(din, me == 0 ? da.view() : ImageView());
      lent.composite(lent.framebuffer(), me == 0 ? db.view() : ImageView());
      EXPECT_TRUE(local_step("comparing", [&] {
        if (me != 0) return;
        da.download(a.view());
        db.download(b.view());
        EXPECT_TRUE(test::same_bytes(a.view(), b.view(), {0, N}))
            << test::first_difference(a.view(), b.view(), {0, N});
      }));
    }
}

// The sparse encoding on the GPU (tiles, TileMask): a copied input's tiles found by the engine give
// the CPU Compositor's bytes for that input; a lent framebuffer with half its tiles flagged empty
// gives the CPU Compositor's bytes for the input with those tiles cleared, whatever they hold;
// with the one pass and with the rounds, three frames each.
TEST(DeviceEngine, SparseTilesEqualTheCompositor) {
  SKIP_WITHOUT_GPU();
  const int me = rank(), P = ranks();
  const std::int64_t w = 83, h = 70, N = w * h;
  for (const Mode mode : kModes)
    for (const ColorFormat f : kFormats)
      for (const bool one_pass : {true, false}) {
        SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(f)) +
                     (one_pass ? " one pass" : " rounds"));
        CompositeOptions o;
        o.mode = mode;
        o.precision = f;
        o.transport = "mpi";
        const ImageDesc d{w, h, f, mode != Mode::over};
        const std::vector<Image> inputs = test::make_images(d, P, [&](int r) {
          return ImageSpec{test::kAllContents[static_cast<std::size_t>(r) % 5], 43, 0.3};
        });
        const Image& mine = inputs[static_cast<std::size_t>(me)];
        const std::vector<std::uint8_t> flags = test::tile_flags(w, h, 17, me);
        Image want_found(d), want_flagged(d);
        {
          Compositor cpu(world(), w, h, o);
          cpu.composite(mine, me == 0 ? want_found.view() : ImageView());
          cpu.composite(test::without_empty_tiles(mine, flags),
                        me == 0 ? want_flagged.view() : ImageView());
        }
        o.device = Device::gpu;
        o.transport = "auto";
        o.encoding = Encoding::sparse;
        o.one_pass = one_pass;
        Compositor copied(world(), w, h, o), lent(world(), w, h, o);
        DeviceImage din(d), dout(d);
        Image got(d);
        if (!local_step("uploading", [&] { din.upload(mine); })) return;
        auto compare = [&](const char* what, const Image& want, int frame) {
          EXPECT_TRUE(local_step("comparing", [&] {
            if (me != 0) return;
            dout.download(got.view());
            EXPECT_TRUE(test::same_bytes(got.view(), want.view(), {0, N}))
                << what << ", frame " << frame << ": "
                << test::first_difference(got.view(), want.view(), {0, N});
          }));
        };
        for (int frame = 0; frame < 3; ++frame) {
          copied.composite(din, me == 0 ? dout.view() : ImageView());
          compare("found tiles", want_found, frame);
          if (!local_step("drawing", [&] {
                const ImageView fb = lent.framebuffer();
                const TileMask t = lent.framebuffer_tiles();
                ASSERT_EQ(static_cast<std::size_t>(t.count()), flags.size());
                if (mode != Mode::depth)
                  NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.color(), mine.view().color(), d.color_bytes(),
                                                 cudaMemcpyHostToDevice));
                if (d.depth)
                  NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.depth(), mine.view().depth(), d.depth_bytes(),
                                                 cudaMemcpyHostToDevice));
                NUMACOMP_CUDA_CHECK(
                    cudaMemcpy(t.flags, flags.data(), flags.size(), cudaMemcpyHostToDevice));
                // NaN colour in a tile flagged empty is never read, so it is no error.
                const auto empty = std::find(flags.begin(), flags.end(), 0);
                if (mode != Mode::depth && f != ColorFormat::rgba8 && empty != flags.end()) {
                  const std::int64_t tile = empty - flags.begin(), tx = TileMask::across(w);
                  Image nan(ImageDesc{1, 1, f, false});
                  nan.set(0, Rgba32f{std::numeric_limits<float>::quiet_NaN(), 0, 0, 1});
                  const std::size_t bpp = bytes_per_pixel(f);
                  const std::int64_t i =
                      (tile / tx) * TileMask::kSide * w + (tile % tx) * TileMask::kSide;
                  NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.color() + static_cast<std::size_t>(i) * bpp,
                                                 nan.view().color(), bpp, cudaMemcpyHostToDevice));
                }
              }))
            return;
          lent.composite(lent.framebuffer(), me == 0 ? dout.view() : ImageView());
          compare("flagged tiles", want_flagged, frame);
        }
      }
}

// NaN colour in one rank's float input is one error on every rank, the output untouched, and the
// next frame composites again; with the one pass (the root checks every rank's colour) and with
// the rounds (each rank checks its own).
TEST(DeviceEngine, NonFiniteColourIsOneErrorOnEveryRank) {
  SKIP_WITHOUT_GPU();
  const int me = rank(), P = ranks();
  const std::int64_t w = 37, h = 11, N = w * h;
  for (const bool one_pass : {true, false})
    for (const Mode mode : {Mode::z, Mode::over})
      for (const ColorFormat f : {ColorFormat::rgba16f, ColorFormat::rgba32f}) {
        SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(f)) +
                     (one_pass ? " one pass" : " rounds"));
        CompositeOptions o;
        o.mode = mode;
        o.precision = f;
        o.device = Device::gpu;
        o.one_pass = one_pass;
        Compositor c(world(), w, h, o);
        const ImageDesc d{w, h, f, mode != Mode::over};
        std::vector<Image> inputs = test::make_images(d, P, [](int) { return ImageSpec{}; });
        Image bad(d);
        DeviceImage din(d), out(d);
        Image host_out(d);
        if (!local_step("uploading", [&] {
              bad = test::make_image(d, ImageSpec{}, me);
              if (me == P - 1) {  // one channel of pixel 3 becomes NaN
                if (f == ColorFormat::rgba32f) {
                  const float nan = std::numeric_limits<float>::quiet_NaN();
                  std::memcpy(bad.view().color() + 3 * 16 + 4, &nan, 4);
                } else {
                  const std::uint16_t nan = 0x7e00u;
                  std::memcpy(bad.view().color() + 3 * 8 + 2, &nan, 2);
                }
              }
              din.upload(bad);
              test::fill_bytes(host_out.view(), kSentinel);
              out.upload(host_out);
            }))
          return;
        std::string what;
        try {
          c.composite(din, me == 0 ? out.view() : ImageView());
          ADD_FAILURE() << "rank " << me << ": no error";
        } catch (const CollectiveError& e) {
          what = e.what();
        }
        EXPECT_NE(what.find("NaN or infinite colour"), std::string::npos) << what;
        const std::vector<std::string> all = test::allgather_strings(world(), what);
        for (const std::string& m : all) EXPECT_EQ(m, all[0]);
        EXPECT_TRUE(local_step("checking the output", [&] {
          if (me != 0) return;
          out.download(host_out.view());
          EXPECT_TRUE(test::all_bytes(host_out.view(), {0, N}, kSentinel)) << "output written";
        }));
        // The next frame, with every input finite, composites.
        if (!local_step("uploading", [&] { din.upload(inputs[static_cast<std::size_t>(me)]); }))
          return;
        EXPECT_NO_THROW(c.composite(din, me == 0 ? out.view() : ImageView()));
      }
}

TEST(DeviceEngine, BadArgumentsThrowOnEveryRank) {
  SKIP_WITHOUT_GPU();
  const int P = ranks();
  CompositeOptions o;
  o.mode = Mode::z;
  o.precision = ColorFormat::rgba8;
  o.device = Device::gpu;
  EXPECT_THROW(Compositor(world(), -16, 8, o), CollectiveError);
  // Options the GPU does not implement, asked for explicitly.
  CompositeOptions narrow = o;
  narrow.wire_color = ColorFormat::rgba8;
  narrow.precision = ColorFormat::rgba32f;
  EXPECT_THROW(Compositor(world(), 16, 8, narrow), CollectiveError);
  CompositeOptions bad = o;
  bad.transport = "carrier-pigeon";
  EXPECT_THROW(Compositor(world(), 16, 8, bad), CollectiveError);
  CompositeOptions sanitize = o;
  sanitize.sanitize = Sanitize::zero;
  EXPECT_THROW(Compositor(world(), 16, 8, sanitize), CollectiveError);
  // With auto, what the GPU cannot do runs on the CPU.
  CompositeOptions fallback = narrow;
  fallback.device = Device::automatic;
  EXPECT_EQ(Compositor(world(), 16, 8, fallback).device(), Device::cpu);
  // Ranks that disagree.
  CompositeOptions odd = o;
  if (rank() == P - 1 && P > 1) odd.precision = ColorFormat::rgba16f;
  if (P > 1) {
    EXPECT_THROW(Compositor(world(), 16, 8, odd), CollectiveError);
  }
  {
    Compositor e(world(), 16, 8, o);
    ASSERT_EQ(e.device(), Device::gpu);
    EXPECT_EQ(e.transport_name(), "cuda-ipc");
    // A host input is refused (on every rank, even if only one rank passes it).
    Image host(ImageDesc{16, 8, ColorFormat::rgba8, true});
    DeviceImage dev(host.desc());
    Image out(ImageDesc{16, 8, ColorFormat::rgba8, true});
    const ConstImageView in = rank() == 0 ? ConstImageView(host) : ConstImageView(dev);
    EXPECT_THROW(e.composite(in, rank() == 0 ? out.view() : ImageView()), CollectiveError);
    // z mode without depth.
    DeviceImage nodepth(ImageDesc{16, 8, ColorFormat::rgba8, false});
    EXPECT_THROW(e.composite(nodepth, rank() == 0 ? out.view() : ImageView()), CollectiveError);
    // A valid region smaller than the image.
    EXPECT_THROW(e.composite(dev, rank() == 0 ? out.view() : ImageView(), Rect{0, 0, 8, 8}),
                 CollectiveError);
    // The engine still works after refusing bad frames.
    EXPECT_NO_THROW(e.composite(dev, rank() == 0 ? out.view() : ImageView()));
  }
  {
    // Non-finite colour in a float input is an error on every rank, as on the CPU.
    CompositeOptions f = o;
    f.precision = ColorFormat::rgba32f;
    Compositor e(world(), 16, 8, f);
    Image host(ImageDesc{16, 8, ColorFormat::rgba32f, true});
    if (rank() == P - 1) reinterpret_cast<float*>(host.view().color())[4 * 37 + 2] = NAN;
    DeviceImage dev(host.desc());
    dev.upload(host);
    Image out(host.desc());
    EXPECT_THROW(e.composite(dev, rank() == 0 ? out.view() : ImageView()), CollectiveError);
    EXPECT_NO_THROW(e.composite(DeviceImage(host.desc()), rank() == 0 ? out.view() : ImageView()));
  }
}

// The benchmark behind `numacomp bench --device gpu`, small: every path must give the CPU result.
TEST(DeviceBench, SmallRunIsIdenticalToCpu) {
  SKIP_WITHOUT_GPU();
  DeviceBenchOptions o;
  o.width = 160;
  o.height = 96;
  o.frames = 2;
  o.warmup = 1;
  o.active = 0.5;
  const DeviceBenchResult r = run_device_bench(world(), o);
  EXPECT_EQ(r.ranks, ranks());
  // Ranks sharing the GPU: the rounds and the one pass, with a copied input and a lent framebuffer.
  EXPECT_EQ(r.rows.size(), ranks() > 1 ? 6u : 4u);
  for (const DeviceBenchRow& row : r.rows) {
    EXPECT_TRUE(row.verified && row.identical) << row.path;
    EXPECT_GT(row.median_ms, 0.0) << row.path;
  }
  EXPECT_GT(r.copy_gbs, 0.0);
  if (rank() == 0) std::printf("%s", r.to_markdown().c_str());
}

// The same with the active pixels in rectangles and the sparse encoding (tiles).
TEST(DeviceBench, SparseRectsAreIdenticalToCpu) {
  SKIP_WITHOUT_GPU();
  DeviceBenchOptions o;
  o.width = 200;
  o.height = 131;
  o.frames = 2;
  o.warmup = 1;
  o.active = 0.25;
  o.rects = true;
  o.sparse = true;
  o.host_staged = false;
  const DeviceBenchResult r = run_device_bench(world(), o);
  EXPECT_EQ(r.rows.size(), ranks() > 1 ? 5u : 3u);
  for (const DeviceBenchRow& row : r.rows) EXPECT_TRUE(row.verified && row.identical) << row.path;
  if (rank() == 0) std::printf("%s", r.to_markdown().c_str());
}

}  // namespace
}  // namespace numacomp
