// The measurements behind docs/SPARSE.md (not a test): which active-pixel encoding to use, what it
// costs, and what row interleaving does to load balance.
//
//   sparse_measure [--size N]                  one process: sections A (bytes), B (speed), C
//   (balance) mpirun -n P sparse_measure --mpi [--size N] [--frames F]   section D: dense against
//   sparse
//                                               compositing through the real engine
//
// A. Bytes of one piece, for several scenes and wire formats: dense (n P), a bitmask (n/8 + a P)
//    and the run encoding numacomp uses (min(4 R + a P, n P) + 32-byte header).
// B. Time per pixel to move one piece from a sender to a receiver's accumulator: dense blend;
//    runs (encode in place, blend only active pixels); bitmask (build mask, compact, blend by
//    scanning the mask).
// C. Load balance: radix-k simulated on activity bitsets (which pixels each rank receives in each
//    round), max over ranks against the mean, with and without row interleaving.
// D. Median composite + gather time and bytes, dense against sparse variants, both transports.
#include <mpi.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "collectives/sparse.hpp"
#include "runtime/image.hpp"
#include "runtime/names.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// --- scenes -----------------------------------------------------------------------------------
// Rank images made of shaded discs (sphere impostors): opaque in z mode, translucent in over mode.
struct Disc {
  double cx, cy, r, z;
};

enum class Scene { scale1, clustered, disc, full, noise, alternating };
const char* name(Scene s) {
  static constexpr std::string_view names[] = {"scale1",    "clustered", "disc",
                                               "full 100%", "noise",     "alternating"};
  return name_of(s, names).data();  // literals: terminated
}

// scale1: 8 discs spread over the image, about 15% active per rank (the seed paper's Scale-1 scene
// has 10 to 24%); clustered: the same discs confined to the top quarter of the rows; disc: one
// centred disc covering `fraction` (clipped to the image); full: every pixel; noise: each pixel
// active with probability `fraction`; alternating: every other pixel.
Image make_scene(Scene s, std::int64_t w, std::int64_t h, int rank, double fraction, bool z) {
  Image img(ImageDesc{w, h, ColorFormat::rgba32f, true});
  Rng rng(test::hash_of(4242, static_cast<std::uint64_t>(rank), static_cast<std::uint64_t>(s)));
  std::vector<Disc> discs;
  const double side = static_cast<double>(std::min(w, h));
  switch (s) {
    case Scene::scale1:
    case Scene::clustered:
      for (int i = 0; i < 8; ++i) {
        const double r = side * (0.06 + 0.04 * rng.uniform());
        const double cy = s == Scene::clustered ? h * 0.25 * rng.uniform() : h * rng.uniform();
        discs.push_back({w * rng.uniform(), cy, r, 1 + rng.uniform()});
      }
      break;
    case Scene::disc:
      discs.push_back({w / 2.0, h / 2.0, std::sqrt(fraction * w * h / M_PI), 1.5});
      break;
    default:
      break;
  }
  for (std::int64_t y = 0; y < h; ++y)
    for (std::int64_t x = 0; x < w; ++x) {
      const std::int64_t i = y * w + x;
      bool on = false;
      float depth = kEmptyDepth;
      if (s == Scene::noise) {
        on = rng.uniform() < fraction;
        depth = static_cast<float>(1 + rng.uniform());
      } else if (s == Scene::alternating) {
        on = i % 2 == 1;
        depth = 1.5f;
      } else if (s == Scene::full) {
        on = true;
        depth = static_cast<float>(1 + rng.uniform());
      } else {
        for (const Disc& d : discs) {
          const double dx = x + 0.5 - d.cx, dy = y + 0.5 - d.cy, q = dx * dx + dy * dy;
          if (q >= d.r * d.r) continue;
          const float zz = static_cast<float>(d.z - 0.5 * std::sqrt(d.r * d.r - q) / d.r);
          if (!on || zz < depth) depth = zz;
          on = true;
        }
      }
      if (!on) continue;
      const float a = z ? 1.0f : 0.5f, shade = 0.25f + 0.5f * static_cast<float>(depth - 1);
      img.set(i, {a * shade, a * 0.5f, a * (1 - shade), a});
      img.set_depth(i, depth);
    }
  return img;
}

Rect bbox(const Image& img) {
  const std::int64_t w = img.desc().width, h = img.desc().height;
  std::int64_t x0 = w, y0 = h, x1 = 0, y1 = 0;
  for (std::int64_t y = 0; y < h; ++y)
    for (std::int64_t x = 0; x < w; ++x)
      if (img.depth(y * w + x) < kEmptyDepth) {
        x0 = std::min(x0, x), x1 = std::max(x1, x + 1), y0 = std::min(y0, y),
        y1 = std::max(y1, y + 1);
      }
  return x1 > x0 ? Rect{x0, y0, x1 - x0, y1 - y0} : Rect{};
}

// A working image of one wire format, loaded through the engine's own load_pixels, with the wire
// planes a narrowing wire format encodes into (as the compositor's exposed memory has them).
struct Work {
  WireFormat w;
  std::vector<std::byte> color, wire_color, wire_depth;
  std::vector<float> depth;
  Planes planes() {
    return {w.has_color ? color.data() : nullptr, w.has_depth ? depth.data() : nullptr,
            wire_color.empty() ? nullptr : wire_color.data(),
            wire_depth.empty() ? nullptr : wire_depth.data()};
  }
};

Work load(const WireFormat& w, const Image& src) {
  Work k;
  k.w = w;
  const std::int64_t n = src.desc().pixels();
  k.color.resize(w.has_color ? static_cast<std::size_t>(n) * bytes_per_pixel(w.work) : 0);
  k.depth.resize(w.has_depth ? static_cast<std::size_t>(n) : 0);
  if (!w.identity()) {
    k.wire_color.resize(w.has_color ? static_cast<std::size_t>(n) * bytes_per_pixel(w.color) : 0);
    k.wire_depth.resize(w.has_depth ? static_cast<std::size_t>(n) * w.depth_bytes() : 0);
  }
  load_pixels(w, DepthCodec{w.depth, 0.0, 4.0}, !w.alpha, src, 0, k.planes(), 0, n);
  return k;
}

ValidMask all_valid(std::int64_t n) {
  ValidMask v;
  v.reset(n);
  v.set(0, n);
  return v;
}

struct Format {
  const char* label;
  WireFormat w;
};

std::vector<Format> formats() {
  constexpr auto f = &WireFormat::of;
  using CF = ColorFormat;
  return {
      {"z rgba32f+f32 (20 B)", f(Mode::z, CF::rgba32f, CF::rgba32f, true, DepthWire::f32)},
      {"z rgba8+f32 (8 B)", f(Mode::z, CF::rgba8, CF::rgba8, true, DepthWire::f32)},
      {"z opaque rgb8+u16 (5 B)", f(Mode::z, CF::rgba32f, CF::rgba8, false, DepthWire::u16)},
      {"over rgba16f (8 B)", f(Mode::over, CF::rgba32f, CF::rgba16f, true, DepthWire::f32)},
      {"over rgba8 (4 B)", f(Mode::over, CF::rgba8, CF::rgba8, true, DepthWire::f32)},
      {"depth u16 (2 B)", f(Mode::depth, CF::rgba32f, CF::rgba32f, true, DepthWire::u16)},
  };
}

struct SceneCase {
  Scene s;
  double fraction;
  std::string label() const {
    char b[64];
    if (s == Scene::disc || s == Scene::noise)
      std::snprintf(b, sizeof b, "%s %.0f%%", name(s), fraction * 100);
    else
      std::snprintf(b, sizeof b, "%s", name(s));
    return b;
  }
};

const SceneCase kScenes[] = {{Scene::scale1, 0},   {Scene::disc, 0.01},  {Scene::disc, 0.10},
                             {Scene::disc, 0.25},  {Scene::disc, 0.50},  {Scene::full, 1.0},
                             {Scene::noise, 0.10}, {Scene::noise, 0.30}, {Scene::alternating, 0}};

// --- A: bytes ---------------------------------------------------------------------------------

void section_a(std::int64_t side) {
  const std::int64_t n = side * side;
  std::printf("\nA. Bytes of one %lldx%lld piece, relative to dense (dense = 1.000)\n",
              static_cast<long long>(side), static_cast<long long>(side));
  std::printf("%-24s %-14s %8s %8s %10s %10s %9s\n", "wire format", "scene", "active", "runs/px",
              "bitmask", "runs", "chosen");
  for (const Format& f : formats())
    for (const SceneCase& sc : kScenes) {
      const Image img = make_scene(sc.s, side, side, 0, sc.fraction, f.w.mode != Mode::over);
      Work k = load(f.w, img);
      ValidMask v = all_valid(n);
      std::vector<RunWord> runs(static_cast<std::size_t>(n));
      const PieceHeader h = encode_piece(f.w, k.planes(), v, {0, n}, runs.data(), Encoding::sparse);
      // Active pixels a and run words R, counted here whatever the encoder chose.
      std::int64_t a = 0, r = 0, gap = 0, len = 0;
      for (std::int64_t i = 0; i < n; ++i) {
        const bool on = f.w.mode == Mode::over ? img.get(i).a > 0 : img.depth(i) < kEmptyDepth;
        if (!on) {
          ++gap;
          len = 0;
          continue;
        }
        ++a;
        if (len == 0 || len == kMaxRun) {  // a new word: skip words for long gaps first
          r += 1 + gap / (kMaxRun + 1);
          gap = 0;
          len = 0;
        }
        ++len;
      }
      const double P = static_cast<double>(f.w.pixel_bytes()), dense = n * P;
      const double bitmask = (n + 7) / 8 + a * P + sizeof(PieceHeader);
      const double as_runs = 4.0 * r + a * P + sizeof(PieceHeader);
      const double chosen = static_cast<double>(h.payload_bytes(f.w) + sizeof(PieceHeader));
      std::printf("%-24s %-14s %7.1f%% %8.4f %10.3f %10.3f %9.3f\n", f.label, sc.label().c_str(),
                  100.0 * a / n, static_cast<double>(r) / n, bitmask / dense, as_runs / dense,
                  chosen / dense);
    }
}

// --- B: speed ---------------------------------------------------------------------------------

// The bitmask alternative, for comparison: a mask of n bits, then the active pixels packed.
struct Bitmask {
  std::vector<std::uint64_t> bits;
  std::int64_t active = 0;
};

Bitmask bitmask_encode(const WireFormat& w, Work& k, std::int64_t n) {
  Bitmask m;
  m.bits.assign(static_cast<std::size_t>((n + 63) / 64), 0);
  const std::size_t bpp = bytes_per_pixel(w.work);
  std::int64_t out = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const bool on = k.depth[static_cast<std::size_t>(i)] < kEmptyDepth;
    if (!on) continue;
    m.bits[static_cast<std::size_t>(i >> 6)] |= std::uint64_t{1} << (i & 63);
    std::memmove(k.color.data() + out * bpp, k.color.data() + i * bpp, bpp);
    k.depth[static_cast<std::size_t>(out)] = k.depth[static_cast<std::size_t>(i)];
    ++out;
  }
  m.active = out;
  return m;
}

void bitmask_blend(const WireFormat& w, const Bitmask& m, const Work& in, Work& acc,
                   std::int64_t n) {
  const std::size_t bpp = bytes_per_pixel(w.work);
  std::int64_t k = 0;
  for (std::size_t wi = 0; wi < m.bits.size(); ++wi) {
    std::uint64_t b = m.bits[wi];
    while (b) {
      const std::int64_t i = static_cast<std::int64_t>(wi * 64) + std::countr_zero(b);
      // Extend to the run of consecutive set bits in this word, blending it in one call.
      std::int64_t len = std::countr_one(b >> (i & 63));
      blend_z(w.work, in.color.data() + k * bpp, in.depth.data() + k, acc.color.data() + i * bpp,
              acc.depth.data() + i, acc.color.data() + i * bpp, acc.depth.data() + i, len);
      k += len;
      b &= len + (i & 63) >= 64 ? 0 : ~((std::uint64_t{1} << (len + (i & 63))) - 1);
    }
  }
  (void)n;
}

template <class F>
double best_ms(int reps, F&& f) {
  double best = 1e300;
  for (int i = 0; i < reps; ++i) {
    const double t0 = now_ms();
    f();
    best = std::min(best, now_ms() - t0);
  }
  return best;
}

void section_b(std::int64_t side) {
  const std::int64_t n = side * side;
  std::printf(
      "\nB. Moving one %lldx%lld piece into an accumulator (ns per pixel of the piece, "
      "best of 5; z mode)\n",
      static_cast<long long>(side), static_cast<long long>(side));
  std::printf("%-22s %-14s %10s %10s %10s %10s %10s\n", "working/wire", "scene", "dense",
              "runs enc", "runs blend", "runs total", "bitmask");
  WireFormat w32;
  w32.mode = Mode::z;
  WireFormat w16 = w32;
  w16.color = ColorFormat::rgba16f;
  WireFormat w8 = w32;
  w8.work = w8.color = ColorFormat::rgba8;
  const std::pair<const char*, WireFormat> ws[] = {
      {"rgba32f/rgba32f", w32}, {"rgba32f/rgba16f", w16}, {"rgba8/rgba8", w8}};
  const SceneCase scenes[] = {{Scene::scale1, 0},  {Scene::disc, 0.10}, {Scene::disc, 0.25},
                              {Scene::disc, 0.50}, {Scene::full, 1.0},  {Scene::noise, 0.30}};
  for (const auto& [label, w] : ws)
    for (const SceneCase& sc : scenes) {
      const Image img = make_scene(sc.s, side, side, 0, sc.fraction, true);
      const Image back = make_scene(Scene::scale1, side, side, 1, 0, true);
      const Work sender = load(w, img), acc0 = load(w, back);
      const double per = 1e6 / static_cast<double>(n);
      // Dense: the sender converts every pixel when the wire format is narrower (nothing
      // otherwise), the receiver blends every pixel.
      Work acc = acc0, sd = sender;
      PieceHeader hd;
      double dense_enc = 1e300, dense_blend = 1e300;
      for (int i = 0; i < 5; ++i) {
        sd = sender;
        ValidMask v = all_valid(n);
        double t0 = now_ms();
        hd = encode_piece(w, sd.planes(), v, {0, n}, nullptr, Encoding::dense);
        dense_enc = std::min(dense_enc, now_ms() - t0);
        acc = acc0;
        t0 = now_ms();
        blend_piece(w, piece_at(w, hd, sd.planes(), {0, n}, nullptr), acc.planes(), v, {0, n},
                    true);
        dense_blend = std::min(dense_blend, now_ms() - t0);
      }
      const double dense = dense_enc + dense_blend;
      // Runs: encode in place on the sender, blend on the receiver.
      std::vector<RunWord> runs(static_cast<std::size_t>(n));
      Work s = sender;
      PieceHeader h;
      double enc = 1e300;
      for (int i = 0; i < 5; ++i) {
        s = sender;
        ValidMask v = all_valid(n);
        const double t0 = now_ms();
        h = encode_piece(w, s.planes(), v, {0, n}, runs.data(), Encoding::sparse);
        enc = std::min(enc, now_ms() - t0);
      }
      const PieceView view = piece_at(w, h, s.planes(), {0, n}, runs.data());
      double blend = 1e300;
      for (int i = 0; i < 5; ++i) {
        acc = acc0;
        ValidMask v = all_valid(n);
        const double t0 = now_ms();
        blend_piece(w, view, acc.planes(), v, {0, n}, true);
        blend = std::min(blend, now_ms() - t0);
      }
      // Bitmask (identity formats only: it is a comparison of the layouts, not of conversions).
      double bm = -1;
      if (w.identity()) {
        double e = 1e300, b = 1e300;
        for (int i = 0; i < 5; ++i) {
          Work s2 = sender;
          double t0 = now_ms();
          const Bitmask m = bitmask_encode(w, s2, n);
          e = std::min(e, now_ms() - t0);
          acc = acc0;
          t0 = now_ms();
          bitmask_blend(w, m, s2, acc, n);
          b = std::min(b, now_ms() - t0);
        }
        bm = e + b;
      }
      std::printf("%-22s %-14s %10.2f %10.2f %10.2f %10.2f ", label, sc.label().c_str(),
                  dense * per, enc * per, blend * per, (enc + blend) * per);
      if (bm >= 0)
        std::printf("%10.2f\n", bm * per);
      else
        std::printf("%10s\n", "-");
    }
}

// --- C: load balance --------------------------------------------------------------------------

using Bits = std::vector<std::uint64_t>;

std::int64_t popcount_range(const Bits& b, Range r) {
  std::int64_t n = 0;
  for (std::int64_t i = r.begin; i < r.end;) {
    const std::int64_t w = i >> 6, bit = i & 63, m = std::min<std::int64_t>(64 - bit, r.end - i);
    const std::uint64_t mask = m == 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << m) - 1) << bit;
    n += std::popcount(b[static_cast<std::size_t>(w)] & mask);
    i += m;
  }
  return n;
}

void or_range(Bits& dst, const Bits& src, Range r) {
  for (std::int64_t i = r.begin; i < r.end; ++i)
    if (src[static_cast<std::size_t>(i >> 6)] >> (i & 63) & 1)
      dst[static_cast<std::size_t>(i >> 6)] |= std::uint64_t{1} << (i & 63);
}

// Per rank: active pixels received in each round (folds count as round -1, reported in round 0).
std::vector<std::vector<std::int64_t>> simulate(const Plan& plan, std::vector<Bits> act) {
  const int P = plan.ranks;
  std::vector<std::vector<std::int64_t>> got(static_cast<std::size_t>(P),
                                             std::vector<std::int64_t>(plan.k.size() + 1, 0));
  const Range all{0, plan.pixels};
  for (int r = 0; r < P; ++r) {
    const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
    if (rp.fold == RankPlan::Fold::receive) {
      got[static_cast<std::size_t>(r)][0] +=
          popcount_range(act[static_cast<std::size_t>(rp.fold_peer)], all);
      or_range(act[static_cast<std::size_t>(r)], act[static_cast<std::size_t>(rp.fold_peer)], all);
    }
  }
  for (int round = 0; round < plan.rounds(); ++round) {
    std::vector<Bits> next = act;
    for (int r = 0; r < P; ++r) {
      const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
      if (rp.fold == RankPlan::Fold::send) continue;
      const Round& rd = rp.rounds[static_cast<std::size_t>(round)];
      const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
      for (int m : rd.group) {
        if (m == r) continue;
        got[static_cast<std::size_t>(r)][static_cast<std::size_t>(round) + 1] +=
            popcount_range(act[static_cast<std::size_t>(m)], mine);
        or_range(next[static_cast<std::size_t>(r)], act[static_cast<std::size_t>(m)], mine);
      }
    }
    act = std::move(next);
  }
  return got;
}

Bits activity(const Image& img, const std::vector<std::int64_t>& rows) {
  const std::int64_t w = img.desc().width, h = img.desc().height;
  Bits b(static_cast<std::size_t>((w * h + 63) / 64), 0);
  for (std::int64_t v = 0; v < h; ++v) {
    const std::int64_t y = rows.empty() ? v : rows[static_cast<std::size_t>(v)];
    for (std::int64_t x = 0; x < w; ++x)
      if (img.depth(y * w + x) < kEmptyDepth) {
        const std::int64_t i = v * w + x;
        b[static_cast<std::size_t>(i >> 6)] |= std::uint64_t{1} << (i & 63);
      }
  }
  return b;
}

void section_c(std::int64_t side) {
  std::printf(
      "\nC. Load balance: active pixels received per rank (all rounds), max / mean over "
      "ranks, and the worst round's max / mean (%lldx%lld, scenes per rank)\n",
      static_cast<long long>(side), static_cast<long long>(side));
  std::printf("%-4s %-10s %-10s %14s %14s %14s %14s %14s %14s\n", "P", "k", "scene",
              "total max/mean", "interleaved", "in blocks", "worst round", "interleaved",
              "in blocks");
  for (int P : {4, 8, 16})
    for (Scene s : {Scene::scale1, Scene::clustered})
      for (const Strategy& st :
           {Strategy{Strategy::Kind::bswap, {}}, Strategy{Strategy::Kind::direct, {}}}) {
        const std::vector<int> k = resolve_k(st, P);
        const Plan plan = make_plan(P, k, {}, side * side);
        std::vector<Image> imgs;
        for (int r = 0; r < P; ++r) imgs.push_back(make_scene(s, side, side, r, 0, true));
        double res[3][2];
        // Not interleaved; single rows; blocks as the Compositor deals them (interleave_block).
        for (int inter = 0; inter < 3; ++inter) {
          const int parts = static_cast<int>(plan.virtual_ranks.size());
          const std::vector<std::int64_t> rows =
              inter ? interleaved_rows(side, parts,
                                       inter == 2 ? interleave_block(side, side, parts) : 1)
                    : std::vector<std::int64_t>{};
          std::vector<Bits> act;
          for (const Image& img : imgs) act.push_back(activity(img, rows));
          const auto got = simulate(plan, act);
          double tmax = 0, tsum = 0, worst = 0;
          for (std::size_t round = 0; round <= k.size(); ++round) {
            double rmax = 0, rsum = 0;
            int cnt = 0;
            for (int r = 0; r < P; ++r) {
              if (plan.rank[static_cast<std::size_t>(r)].fold == RankPlan::Fold::send) continue;
              rmax = std::max(rmax, static_cast<double>(got[static_cast<std::size_t>(r)][round]));
              rsum += static_cast<double>(got[static_cast<std::size_t>(r)][round]);
              ++cnt;
            }
            if (rsum > 0) worst = std::max(worst, rmax / (rsum / cnt));
          }
          int cnt = 0;
          for (int r = 0; r < P; ++r) {
            if (plan.rank[static_cast<std::size_t>(r)].fold == RankPlan::Fold::send) continue;
            double t = 0;
            for (std::int64_t g : got[static_cast<std::size_t>(r)]) t += static_cast<double>(g);
            tmax = std::max(tmax, t);
            tsum += t;
            ++cnt;
          }
          res[inter][0] = tsum > 0 ? tmax / (tsum / cnt) : 1;
          res[inter][1] = worst;
        }
        std::printf("%-4d %-10s %-10s %14.2f %14.2f %14.2f %14.2f %14.2f %14.2f\n", P,
                    test::to_string(k).c_str(), name(s), res[0][0], res[1][0], res[2][0], res[0][1],
                    res[1][1], res[2][1]);
      }
}

// --- D: the real engine -----------------------------------------------------------------------

void section_d(std::int64_t side, int frames) {
  int rank = 0, P = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &P);
  if (rank == 0)
    std::printf(
        "\nD. Compositing %lldx%lld rgba32f z mode on %d ranks, scale1 scene (regions = "
        "bounding box of each rank's discs), median of %d frames\n",
        static_cast<long long>(side), static_cast<long long>(side), P, frames);
  const Image img = make_scene(Scene::scale1, side, side, rank, 0, true);
  const Rect box = bbox(img);
  struct Variant {
    const char* label;
    Encoding e;
    bool region;
    std::optional<ColorFormat> wire;
    bool opaque;
    DepthWire depth;
    bool interleave;
  };
  const Variant vs[] = {
      {"dense", Encoding::dense, false, {}, false, DepthWire::f32, false},
      {"dense + region", Encoding::dense, true, {}, false, DepthWire::f32, false},
      {"sparse + region", Encoding::sparse, true, {}, false, DepthWire::f32, false},
      {"sparse + interleave", Encoding::sparse, true, {}, false, DepthWire::f32, true},
      {"sparse + rgba16f", Encoding::sparse, true, ColorFormat::rgba16f, false, DepthWire::f32,
       false},
      {"sparse + rgb8/u16", Encoding::sparse, true, ColorFormat::rgba8, true, DepthWire::u16,
       false},
  };
  if (rank == 0)
    std::printf("%-10s %-22s %12s %12s %14s %12s %12s\n", "transport", "variant", "composite ms",
                "gather ms", "bytes sent", "pixels sent", "max blended");
  for (const char* transport : {"mpi", "shm"})
    for (const Variant& v : vs) {
      CompositeOptions o;
      o.mode = Mode::z;
      o.precision = ColorFormat::rgba32f;
      o.transport = transport;
      o.encoding = v.e;
      o.wire_color = v.wire;
      o.opaque = v.opaque;
      o.wire_depth = v.depth;
      o.depth_near = 0;
      o.depth_far = 4;
      o.interleave = v.interleave;
      Compositor comp(MPI_COMM_WORLD, side, side, o);
      Image out(ImageDesc{side, side, ColorFormat::rgba32f, true});
      std::vector<double> tc, tg;
      FrameStats last;
      for (int f = 0; f < frames + 1; ++f) {
        MPI_Barrier(MPI_COMM_WORLD);
        const FrameStats st = comp.composite(img, rank == 0 ? out.view() : ImageView(),
                                             v.region ? box : Rect::full(side, side));
        last = reduce_stats(MPI_COMM_WORLD, st);
        if (f > 0) tc.push_back(last.composite_ms), tg.push_back(last.gather_ms);  // skip warm-up
      }
      std::sort(tc.begin(), tc.end());
      std::sort(tg.begin(), tg.end());
      if (rank == 0)
        std::printf("%-10s %-22s %12.2f %12.2f %14llu %12llu %12llu\n", transport, v.label,
                    tc[tc.size() / 2], tg[tg.size() / 2],
                    static_cast<unsigned long long>(last.bytes_sent),
                    static_cast<unsigned long long>(last.pixels_sent),
                    static_cast<unsigned long long>(last.max_blended_pixels));
    }
}

}  // namespace
}  // namespace numacomp

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  std::int64_t side = 1024;
  int frames = 5;
  bool mpi = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--size" && i + 1 < argc)
      side = std::stoll(argv[++i]);
    else if (a == "--frames" && i + 1 < argc)
      frames = std::stoi(argv[++i]);
    else if (a == "--mpi")
      mpi = true;
    else {
      std::fprintf(stderr, "usage: sparse_measure [--size N] [--mpi [--frames F]]\n");
      MPI_Finalize();
      return 2;
    }
  }
  if (mpi) {
    numacomp::section_d(side, frames);
  } else {
    numacomp::section_a(side);
    numacomp::section_b(side);
    numacomp::section_c(side);
  }
  MPI_Finalize();
  return 0;
}
