// Frame-loop properties of the Compositor that hold on every path: a frame allocates nothing once
// the compositor is built and warmed up, and a lent framebuffer composites to the same bytes as
// a copied input. Run under mpirun at several rank counts.
#include <gtest/gtest.h>
#include <mpi.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/reference.hpp"
#include "test_util.hpp"

// Counting replacements of the global allocation functions: while `counting` is set, every C++
// allocation of this process is counted (MPI's own mallocs are not C++ allocations).
namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  return operator new(n);
}
void* operator new(std::size_t n, std::align_val_t a) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1);
  const std::size_t al = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return operator new(n, a);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}

namespace numacomp {
namespace {

using test::rank;
using test::ranks;
using test::world;

struct FrameSetup {
  Mode mode;
  ColorFormat precision;
  Encoding encoding;
  const char* transport;
  bool gather;
  std::optional<ColorFormat> wire;
  DepthWire depth_wire = DepthWire::f32;  // quantised: over [0, 1], where the tests' depths lie

  std::string label() const {
    return std::string(to_string(mode)) + " " + std::string(to_string(precision)) + " " +
           std::string(to_string(encoding)) + " " + transport +
           (gather ? " gather" : " distributed") +
           (wire ? " wire " + std::string(to_string(*wire)) : "") +
           (depth_wire != DepthWire::f32 ? " depth " + std::string(to_string(depth_wire)) : "");
  }
  CompositeOptions options() const {
    CompositeOptions o;
    o.mode = mode;
    o.precision = precision;
    o.encoding = encoding;
    o.transport = transport;
    o.gather = gather;
    o.wire_color = wire;
    o.wire_depth = depth_wire;
    if (depth_wire != DepthWire::f32) {
      o.depth_near = 0;
      o.depth_far = 1;
    }
    o.order = test::random_order(ranks(), 17);
    o.root = ranks() - 1;
    return o;
  }
};

std::vector<FrameSetup> setups() {
  std::vector<FrameSetup> out;
  for (Mode mode : {Mode::z, Mode::over, Mode::depth})
    for (ColorFormat f : test::kFormats)
      for (Encoding e : {Encoding::dense, Encoding::sparse})
        for (const char* t : {"mpi", "shm"})
          for (bool gather : {true, false}) {
            if (mode == Mode::depth && f != ColorFormat::rgba32f) continue;
            out.push_back({mode, f, e, t, gather, std::nullopt});
          }
  // A wire narrower than the working precision rounds the framebuffer in place.
  out.push_back({Mode::z, ColorFormat::rgba32f, Encoding::sparse, "shm", true, ColorFormat::rgba8});
  out.push_back(
      {Mode::over, ColorFormat::rgba32f, Encoding::dense, "mpi", true, ColorFormat::rgba16f});
  // Quantised depth: the load writes the codes over the framebuffer's depths in place.
  out.push_back(
      {Mode::z, ColorFormat::rgba8, Encoding::sparse, "shm", true, std::nullopt, DepthWire::u16});
  return out;
}

test::ImageSpec spec_of(Mode mode, int frame, int r) {
  const test::Content c[] = {test::Content::sparse, test::Content::translucent, test::Content::ties,
                             test::Content::empty};
  return test::ImageSpec{mode == Mode::over && c[(frame + r) % 4] == test::Content::ties
                             ? test::Content::translucent
                             : c[(frame + r) % 4],
                         static_cast<std::uint64_t>(300 + 7 * frame + r), 0.3};
}

// The renderer's part: the image drawn into a lent framebuffer of its size and format.
void draw_into(const ImageView& fb, const Image& image) {
  const ConstImageView in = image.view();
  if (fb.color())
    std::memcpy(fb.color(), in.color(), static_cast<std::size_t>(in.desc().color_bytes()));
  if (fb.depth())
    std::memcpy(fb.depth(), in.depth(), static_cast<std::size_t>(in.desc().depth_bytes()));
}

// 100 frames after a warm-up allocate nothing, on every rank.
TEST(Frames, NoAllocationPerFrame) {
  {  // the counter itself sees an allocation
    counting = true;
    auto probe = std::make_unique<std::vector<int>>(100);
    counting = false;
    ASSERT_EQ(allocations.exchange(0), 2) << "the counting operator new is not in use";
  }
  const std::int64_t w = 37, h = 23;
  for (const FrameSetup& s : setups()) {
    SCOPED_TRACE(s.label());
    const CompositeOptions opts = s.options();
    Compositor comp(world(), w, h, opts);
    const ImageDesc in_desc{w, h, ColorFormat::rgba32f, s.mode != Mode::over};
    std::vector<Image> inputs;
    for (int f = 0; f < 4; ++f)
      inputs.push_back(test::make_image(in_desc, spec_of(s.mode, f, rank()), rank()));
    const bool has_output = !s.gather || rank() == opts.root;
    Image out(ImageDesc{w, h, s.precision, s.mode != Mode::over});
    for (int f = 0; f < 3; ++f)
      comp.composite(inputs[f % 4], has_output ? out.view() : ImageView());
    MPI_Barrier(world());
    allocations = 0;
    counting = true;
    for (int f = 0; f < 100; ++f)
      comp.composite(inputs[f % 4], has_output ? out.view() : ImageView());
    counting = false;
    long n = allocations.load();
    MPI_Allreduce(MPI_IN_PLACE, &n, 1, MPI_LONG, MPI_MAX, world());
    EXPECT_EQ(n, 0) << "allocations in 100 frames (max over ranks)";
  }
}

// Drawing into framebuffer() and compositing it gives the bytes of compositing a copy.
TEST(Frames, FramebufferEqualsCopiedInput) {
  for (auto [w, h] : {std::pair<std::int64_t, std::int64_t>{41, 29}, {1, 1}, {300, 7}})
    for (const FrameSetup& s : setups()) {
      SCOPED_TRACE(s.label() + " " + std::to_string(w) + "x" + std::to_string(h));
      const CompositeOptions opts = s.options();
      Compositor copied(world(), w, h, opts), lent(world(), w, h, opts);
      const bool has_output = !s.gather || rank() == opts.root;
      const ImageDesc out_desc{w, h, s.precision, s.mode != Mode::over};
      Image a(out_desc), b(out_desc);
      for (int f = 0; f < 3; ++f) {
        SCOPED_TRACE("frame " + std::to_string(f));
        const ImageDesc in_desc{w, h, s.precision, s.mode != Mode::over};
        Image input = test::make_image(in_desc, spec_of(s.mode, f, rank()), rank());
        const Image before = input;
        test::fill_bytes(a.view(), 0x5a);
        test::fill_bytes(b.view(), 0xa5);
        copied.composite(input, has_output ? a.view() : ImageView());
        // The renderer's part: write the same image into the lent framebuffer.
        const ImageView fb = lent.framebuffer();
        ASSERT_EQ(fb.desc().width, w);
        ASSERT_EQ(fb.desc().height, h);
        ASSERT_EQ(fb.desc().color, s.precision);
        draw_into(fb, input);
        lent.composite(fb, has_output ? b.view() : ImageView());
        EXPECT_TRUE(test::same_bytes(input.view(), before.view(), {0, w * h}))
            << "the copied input changed";
        if (!has_output) continue;
        const ImageView av = a.view(), bv = b.view();
        const std::vector<Range> written =
            s.gather ? std::vector<Range>{{0, w * h}} : copied.owned_pixels();
        for (const Range& x : written) {
          const std::size_t bpp = bytes_per_pixel(s.precision);
          EXPECT_EQ(std::memcmp(av.color() + x.begin * bpp, bv.color() + x.begin * bpp,
                                static_cast<std::size_t>(x.size()) * bpp),
                    0)
              << "colour differs in [" << x.begin << ", " << x.end << ")";
          if (av.depth()) {
            EXPECT_EQ(std::memcmp(av.depth() + x.begin, bv.depth() + x.begin,
                                  static_cast<std::size_t>(x.size()) * sizeof(float)),
                      0)
                << "depth differs in [" << x.begin << ", " << x.end << ")";
          }
        }
      }
    }
}

// The root's lent result (lend_result), whole, without its depth plane, or its depth plane alone,
// holds the bytes a gather into the caller's own image writes, every frame, whether the other
// ranks write their parts into it themselves (shared memory), send them (MPI, or another
// pretend host) or the input is the lent framebuffer too. The buffer is overwritten with garbage
// before every frame, so a part left unwritten shows.
TEST(Frames, LentResultEqualsCallerOutput) {
  const auto [w, h] = std::pair<std::int64_t, std::int64_t>{43, 27};
  for (int hosts : {1, 2})
    for (const FrameSetup& s : setups()) {
      if (!s.gather) continue;
      for (bool interleave : {false, true}) {
        SCOPED_TRACE(s.label() + (interleave ? " interleave" : "") + " hosts " +
                     std::to_string(hosts));
        CompositeOptions opts = s.options();
        opts.interleave = interleave;
        CompositeOptions lends = opts;
        lends.lend_result = true;
        Config cfg = Config::environment();
        cfg.virtual_hosts = hosts;
        Compositor plain(world(), w, h, opts, cfg), lent(world(), w, h, lends, cfg);
        const bool root = rank() == opts.root;
        const ImageView buf = lent.result_buffer();
        if (!root) {
          EXPECT_EQ(buf.desc().pixels(), 0);
          EXPECT_EQ(buf.color(), nullptr);
        } else {
          ASSERT_EQ(buf.desc().width, w);
          ASSERT_EQ(buf.desc().height, h);
          ASSERT_EQ(buf.desc().color, s.precision);
          ASSERT_EQ(buf.desc().depth, s.mode != Mode::over);
        }
        const ImageDesc d{w, h, s.precision, s.mode != Mode::over};
        Image a(d);
        // Whole; without depth (z mode); depth alone (depth mode).
        const int ways = s.mode == Mode::over ? 1 : 2;
        for (int f = 0; f < 3 * ways; ++f) {
          SCOPED_TRACE("frame " + std::to_string(f));
          const Image input = test::make_image(d, spec_of(s.mode, f, rank()), rank());
          const bool part = f % ways == 1;
          ImageView out;
          if (root) {
            test::fill_bytes(buf, static_cast<unsigned char>(0x5a + f));
            out = !part ? buf
                  : s.mode == Mode::depth
                      ? ImageView(d, nullptr, buf.depth())
                      : ImageView(ImageDesc{w, h, s.precision, false}, buf.color(), nullptr);
          }
          const bool lent_input = f == 2 && !interleave;
          ConstImageView in = input;
          if (lent_input) {
            const ImageView fb = lent.framebuffer();
            draw_into(fb, input);
            in = fb;
          }
          plain.composite(input,
                          root ? ImageView(out.desc(), out.color() ? a.view().color() : nullptr,
                                           out.depth() ? a.view().depth() : nullptr)
                               : ImageView());
          lent.composite(in, out);
          if (!root) continue;
          const std::size_t bpp = bytes_per_pixel(s.precision);
          if (out.color()) {
            EXPECT_EQ(
                std::memcmp(a.view().color(), out.color(), static_cast<std::size_t>(w * h) * bpp),
                0)
                << "colour differs";
          }
          if (out.depth()) {
            EXPECT_EQ(std::memcmp(a.view().depth(), out.depth(),
                                  static_cast<std::size_t>(w * h) * sizeof(float)),
                      0)
                << "depth differs";
          }
        }
      }
    }
  CompositeOptions bad;
  bad.gather = false;
  bad.lend_result = true;
  EXPECT_THROW(Compositor(world(), 4, 4, bad), Error);
}

// far_depth: depths at or beyond it are background while loading, exactly as if the caller had
// mapped them to +infinity first (every strategy's result equal byte for byte).
TEST(Frames, FarDepthEqualsMappedInput) {
  const std::int64_t w = 45, h = 31;
  for (Mode mode : {Mode::z, Mode::depth})
    for (Encoding e : {Encoding::dense, Encoding::sparse})
      for (const char* t : {"mpi", "shm"}) {
        SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(e)) + " " + t);
        CompositeOptions o;
        o.mode = mode;
        o.precision = ColorFormat::rgba8;
        o.encoding = e;
        o.transport = t;
        o.order = test::random_order(ranks(), 5);
        CompositeOptions far = o;
        far.far_depth = 1.0f;
        Compositor plain(world(), w, h, o), cut(world(), w, h, far);
        const ImageDesc d{w, h, ColorFormat::rgba8, true};
        Image raw = test::make_image(d, test::ImageSpec{test::Content::translucent, 11}, rank());
        // Depths in [0, 2): about half at or beyond the far plane, and some exactly at it.
        for (std::int64_t i = 0; i < d.pixels(); ++i)
          raw.view().depth()[i] = i % 7 == 0 ? 1.0f : 2.0f * raw.view().depth()[i];
        Image mapped = raw;
        for (std::int64_t i = 0; i < d.pixels(); ++i)
          if (!(mapped.view().depth()[i] < 1.0f)) mapped.view().depth()[i] = kEmptyDepth;
        const bool root = rank() == o.root;
        Image a(d), b(d);
        plain.composite(mapped, root ? a.view() : ImageView());
        cut.composite(raw, root ? b.view() : ImageView());
        if (root) {
          EXPECT_TRUE(test::same_bytes(a.view(), b.view(), {0, w * h}));
        }
      }
  CompositeOptions bad;
  bad.far_depth = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(Compositor(world(), 4, 4, bad), Error);
}

// A rank's own pixels of its first blend left to that blend's kernel
// (CompositeOptions::check_in_first_blend 0) give the bytes and the active-pixel counts of checking
// and loading them in the load (-1): over rgba32f (which defers), with the identity wire and
// rgba16f and rgba8 wire colour, and, as controls that load as before, over rgba8 and z on the
// small frame; dense and sparse, strategies whose first round writes no output and those whose
// first round does (which then check in the load), interleaved rows, a valid region of each rank,
// -0 channels (alone, in empty pixels, and in front of an alpha above 1, where over tells -0 from
// +0), over shared memory, two frames each; and with threads on a frame large enough for them to
// share the blends.
TEST(Frames, ChecksInTheFirstBlendGiveTheLoadsBytes) {
  struct Shape {
    std::int64_t w, h;
    int threads;
  };
  for (const Shape sh : {Shape{67, 41, 1}, Shape{601, 499, 3}})
    for (Mode mode : {Mode::over, Mode::z})
      for (ColorFormat f : {ColorFormat::rgba8, ColorFormat::rgba32f})
        for (Encoding e : {Encoding::dense, Encoding::sparse})
          for (const char* strategy : {"auto", "bswap", "direct"})
            for (int variant = 0; variant < 4; ++variant)
              for (int narrowed = 0; narrowed < 3; ++narrowed) {
                const ColorFormat wire = narrowed == 0   ? f
                                         : narrowed == 1 ? ColorFormat::rgba16f
                                                         : ColorFormat::rgba8;
                const bool control = mode != Mode::over || f != ColorFormat::rgba32f;
                if (control && (sh.threads > 1 || variant > 0 || e != Encoding::sparse)) continue;
                if (narrowed > 0 && (control || (sh.threads > 1 && variant > 0))) continue;
                if (sh.threads > 1 && (variant > 1 || std::string(strategy) == "direct")) continue;
                const std::int64_t w = sh.w, h = sh.h;
                SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(f)) + " " +
                             std::string(to_string(e)) + " " + strategy + " variant " +
                             std::to_string(variant) + " wire " + std::string(to_string(wire)) +
                             " " + std::to_string(w) + "x" + std::to_string(h));
                CompositeOptions o;
                o.mode = mode;
                o.precision = f;
                o.encoding = e;
                o.transport = "shm";
                o.strategy = Strategy::parse(strategy);
                o.order = test::random_order(ranks(), 5);
                o.root = ranks() - 1;
                o.threads = sh.threads;
                o.interleave = variant == 1;
                if (narrowed > 0) o.wire_color = wire;
                const ImageDesc in_desc{w, h, ColorFormat::rgba32f, mode != Mode::over};
                Image input = test::make_image(in_desc, spec_of(mode, variant, rank()), rank());
                if (variant == 3 && mode == Mode::over) {
                  float* px = input.view().pixels<float>();
                  for (std::int64_t i = 0; i < w * h; ++i) {
                    if (i % 7 == 0) px[4 * i + i % 4] = -0.0f;
                    if (i % 11 == 0) std::fill_n(px + 4 * i, 4, -0.0f);
                    if (i % 13 == 0) {
                      px[4 * i + 3] = 1.5f;
                      px[4 * i + 1] = -0.0f;
                    }
                  }
                }
                const Rect valid = variant == 2 ? Rect{3 + rank() % 3, 2, w - 9, h - 5 - rank() % 4}
                                                : Rect::full(w, h);
                const ImageDesc out_desc{w, h, f, mode != Mode::over};
                std::vector<Image> out;
                std::vector<std::uint64_t> active;
                for (const std::int64_t from : {std::int64_t{-1}, std::int64_t{0}}) {
                  o.check_in_first_blend = from;
                  Compositor comp(world(), w, h, o);
                  for (int frame = 0; frame < 2; ++frame) {
                    out.emplace_back(out_desc);
                    test::fill_bytes(out.back().view(), 0x33);
                    const FrameStats st = comp.composite(
                        input, rank() == o.root ? out.back().view() : ImageView(), valid);
                    active.push_back(st.active_pixels);
                  }
                }
                for (int frame = 0; frame < 2; ++frame) {
                  EXPECT_EQ(active[static_cast<std::size_t>(frame)],
                            active[static_cast<std::size_t>(2 + frame)]);
                  if (rank() == o.root) {
                    EXPECT_TRUE(test::same_bytes(out[static_cast<std::size_t>(frame)].view(),
                                                 out[static_cast<std::size_t>(2 + frame)].view(),
                                                 {0, w * h}));
                  }
                }
              }
}

// Threads split large loads, blends and gathers; the bytes do not depend on how many.
TEST(Frames, ThreadsGiveIdenticalBytes) {
  const std::int64_t w = 601, h = 499;  // pieces of a few ranks stay above the split threshold
  for (Mode mode : {Mode::z, Mode::over})
    for (Encoding e : {Encoding::dense, Encoding::sparse})
      for (const char* t : {"mpi", "shm"})
        for (bool gather : {true, false}) {
          FrameSetup s{mode,   mode == Mode::z ? ColorFormat::rgba8 : ColorFormat::rgba32f,
                       e,      t,
                       gather, std::nullopt};
          SCOPED_TRACE(s.label());
          const ImageDesc in_desc{w, h, ColorFormat::rgba32f, mode != Mode::over};
          const Image input = test::make_image(in_desc, spec_of(mode, 1, rank()), rank());
          const ImageDesc out_desc{w, h, ColorFormat::rgba16f, mode != Mode::over};
          std::vector<Image> out;
          for (int threads : {1, 2, 3}) {
            CompositeOptions o = s.options();
            o.threads = threads;
            Compositor comp(world(), w, h, o);
            EXPECT_EQ(comp.threads(), threads);
            out.emplace_back(out_desc);
            test::fill_bytes(out.back().view(), 0x33);
            const bool has_output = !gather || rank() == o.root;
            comp.composite(input, has_output ? out.back().view() : ImageView());
          }
          EXPECT_TRUE(test::same_bytes(out[0].view(), out[1].view(), {0, w * h}));
          EXPECT_TRUE(test::same_bytes(out[0].view(), out[2].view(), {0, w * h}));
        }
}

// The same with the working rows out of the input's order, where the first blend walks them in
// the input's order and the threads share that walk: interleaved rows, and rows ordered as the
// IceT layer stacks a grid of two and of three tile columns (every second or third image row in
// turn). Each thread count also against the reference.
TEST(Frames, ThreadsGiveIdenticalBytesWithRowMaps) {
  const std::int64_t w = 601, h = 499;
  for (Mode mode : {Mode::z, Mode::over})
    for (Encoding e : {Encoding::dense, Encoding::sparse})
      for (int map = 0; map < 3; ++map) {
        FrameSetup s{mode, mode == Mode::z ? ColorFormat::rgba8 : ColorFormat::rgba32f,
                     e,    "shm",
                     true, std::nullopt};
        SCOPED_TRACE(s.label() + " map " + std::to_string(map));
        CompositeOptions base = s.options();
        if (map == 0) base.interleave = true;
        for (std::int64_t c = 0; map > 0 && c < map + 1; ++c)
          for (std::int64_t y = c; y < h; y += map + 1) base.row_order.push_back(y);
        const ImageDesc in_desc{w, h, ColorFormat::rgba32f, mode != Mode::over};
        const Image input = test::make_image(in_desc, spec_of(mode, 1, rank()), rank());
        const ImageDesc out_desc{w, h, s.precision, mode != Mode::over};
        std::vector<Image> out;
        for (int threads : {1, 2, 3}) {
          CompositeOptions o = base;
          o.threads = threads;
          Compositor comp(world(), w, h, o);
          out.emplace_back(out_desc);
          test::fill_bytes(out.back().view(), 0x33);
          comp.composite(input, rank() == o.root ? out.back().view() : ImageView());
        }
        if (rank() != base.root) continue;
        const std::vector<Image> inputs =
            test::make_images(in_desc, ranks(), [mode](int r) { return spec_of(mode, 1, r); });
        const ReferenceImage ref =
            reference_composite(test::views(inputs), mode, base.order, s.precision);
        for (const Image& o : out)
          EXPECT_TRUE(
              test::matches_reference(o.view(), ref, {0, w * h}, mode, s.precision, ranks()));
        EXPECT_TRUE(test::same_bytes(out[0].view(), out[1].view(), {0, w * h}));
        EXPECT_TRUE(test::same_bytes(out[0].view(), out[2].view(), {0, w * h}));
      }
}

TEST(Frames, FramebufferRefusedWithInterleave) {
  CompositeOptions o;
  o.interleave = true;
  Compositor comp(world(), 8, 8, o);
  if (ranks() > 1) {
    EXPECT_THROW(comp.framebuffer(), Error);
  }
}

// Tile flags belong to the GPU's sparse encoding; on the CPU, which finds active pixels itself,
// asking for them is an error that says so.
TEST(Frames, FramebufferTilesAreTheGpus) {
  CompositeOptions o;
  o.encoding = Encoding::sparse;
  Compositor comp(world(), 40, 33, o);
  try {
    comp.framebuffer_tiles();
    ADD_FAILURE() << "framebuffer_tiles() on the CPU did not throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("on the CPU, which finds active pixels itself"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace numacomp
