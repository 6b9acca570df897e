// CUDA compositing kernels. See blend_kernels.hpp for the contract; the comments here say how each
// device operator reproduces its CPU counterpart in runtime/operators.hpp bit for bit.
//
// Every kernel's body is a __host__ __device__ function of (block, grid size, thread), which the
// kernel calls with its built-in indices and the host emulation (blend_emulation.hpp) calls in a
// loop over every block and thread of the same launch geometry. Threads share nothing (no shared
// memory, no barriers, each pixel belongs to one thread), so the sequential loop computes what the
// launch computes, and the kernels' logic (packing, operator order, NaN rules, vector and scalar
// paths, source chunking) is checked against the CPU operators in CI, where there is no GPU. Only
// the rounding primitives differ by side (rn:: of runtime/pixel_rules.hpp): the device uses the
// _rn intrinsics, the host the same IEEE operations (its CUDA sources are compiled with
// -ffp-contract=off).
#include <cuda_fp16.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>

#include "collectives/cuda/blend_emulation.hpp"
#include "collectives/cuda/blend_kernels.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"
#include "runtime/pixel_rules.hpp"

#define HD __host__ __device__ __forceinline__

namespace numacomp {

namespace {

// --- bit casts (the rounding primitives and the pixel rules are in runtime/pixel_rules.hpp) -----

HD std::uint32_t bits_of(float f) {
#ifdef __CUDA_ARCH__
  return __float_as_uint(f);
#else
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
#endif
}
HD float float_of(std::uint32_t u) {
#ifdef __CUDA_ARCH__
  return __uint_as_float(u);
#else
  float f;
  std::memcpy(&f, &u, 4);
  return f;
#endif
}

// --- per-channel operators
// ------------------------------------------------------------------------

HD float d_h2f(std::uint16_t b) {
  return __half2float(__ushort_as_half(b));
}

// Imath's float-to-half (the host's conversion): round to nearest even, overflow to infinity,
// which __float2half_rn also does; for NaN, Imath keeps the sign and the top mantissa bits (forcing
// one bit so the result stays a NaN), where the hardware would return a canonical NaN.
HD std::uint16_t d_f2h(float f) {
  const std::uint32_t u = bits_of(f), ui = u & 0x7fffffffu;
  if (ui > 0x7f800000u) {
    const std::uint32_t m = (ui & 0x7fffffu) >> 13;
    return static_cast<std::uint16_t>(((u >> 16) & 0x8000u) | 0x7c00u | m | (m == 0 ? 1u : 0u));
  }
  return __half_as_ushort(__float2half_rn(f));
}

// --- pixel formats: load, store, over ------------------------------------------------------------
//
// Fmt<P>::Word is the unit a thread moves per pixel. With Vec (every pointer naturally aligned for
// the word) it is one 4-, 8- or 16-byte access; otherwise the pixel struct's own members, which
// need only the alignment C++ guarantees for the pixel type.

template <class P>
struct Fmt;

template <>
struct Fmt<Rgba8> {
  using Word = std::uint32_t;  // r in the low byte (little-endian, as on every CUDA host)
  static constexpr std::size_t kAlign = 4;
  template <bool Vec>
  HD static Word load(const void* base, std::int64_t i) {
    if constexpr (Vec) {
      return static_cast<const Word*>(base)[i];
    } else {
      const Rgba8 p = static_cast<const Rgba8*>(base)[i];
      return p.r | (std::uint32_t{p.g} << 8) | (std::uint32_t{p.b} << 16) |
             (std::uint32_t{p.a} << 24);
    }
  }
  template <bool Vec>
  HD static void store(void* base, std::int64_t i, Word w) {
    if constexpr (Vec) {
      static_cast<Word*>(base)[i] = w;
    } else {
      static_cast<Rgba8*>(base)[i] = {
          static_cast<std::uint8_t>(w), static_cast<std::uint8_t>(w >> 8),
          static_cast<std::uint8_t>(w >> 16), static_cast<std::uint8_t>(w >> 24)};
    }
  }
  HD static Word over(Word f, Word b) {
    const std::uint32_t fa = f >> 24;
    Word r = 0;
#pragma unroll
    for (int c = 0; c < 4; ++c)
      r |= std::uint32_t{over8(static_cast<std::uint8_t>(f >> (8 * c)),
                               static_cast<std::uint8_t>(fa),
                               static_cast<std::uint8_t>(b >> (8 * c)))}
           << (8 * c);
    return r;
  }
  // over(f, b) == f whenever f is opaque: over8(f, 255, b) = f + round(0 * b / 255) = f. Lets the
  // engine skip reading b. Only claimed for rgba8, where it is exact for every b.
  HD static bool opaque(Word f) {
    return (f >> 24) == 255u;
  }
  HD static float4 to_float(Word w) {
    return make_float4(from_unorm8(w & 0xffu), from_unorm8((w >> 8) & 0xffu),
                       from_unorm8((w >> 16) & 0xffu), from_unorm8(w >> 24));
  }
  HD static Word from_float(float4 c) {
    return std::uint32_t{to_unorm8(c.x)} | (std::uint32_t{to_unorm8(c.y)} << 8) |
           (std::uint32_t{to_unorm8(c.z)} << 16) | (std::uint32_t{to_unorm8(c.w)} << 24);
  }
};

template <>
struct Fmt<Rgba16f> {
  using Word = uint2;  // x = r | g << 16, y = b | a << 16
  static constexpr std::size_t kAlign = 8;
  template <bool Vec>
  HD static Word load(const void* base, std::int64_t i) {
    if constexpr (Vec) {
      return static_cast<const Word*>(base)[i];
    } else {
      const Rgba16f p = static_cast<const Rgba16f*>(base)[i];
      return make_uint2(p.r | (std::uint32_t{p.g} << 16), p.b | (std::uint32_t{p.a} << 16));
    }
  }
  template <bool Vec>
  HD static void store(void* base, std::int64_t i, Word w) {
    if constexpr (Vec) {
      static_cast<Word*>(base)[i] = w;
    } else {
      static_cast<Rgba16f*>(base)[i] = {
          static_cast<std::uint16_t>(w.x), static_cast<std::uint16_t>(w.x >> 16),
          static_cast<std::uint16_t>(w.y), static_cast<std::uint16_t>(w.y >> 16)};
    }
  }
  HD static float4 to_float(Word w) {
    return make_float4(
        d_h2f(static_cast<std::uint16_t>(w.x)), d_h2f(static_cast<std::uint16_t>(w.x >> 16)),
        d_h2f(static_cast<std::uint16_t>(w.y)), d_h2f(static_cast<std::uint16_t>(w.y >> 16)));
  }
  HD static Word from_float(float4 c) {
    return make_uint2(d_f2h(c.x) | (std::uint32_t{d_f2h(c.y)} << 16),
                      d_f2h(c.z) | (std::uint32_t{d_f2h(c.w)} << 16));
  }
  // The host's over(Rgba16f, Rgba16f): widen, blend as rgba32f, round once.
  HD static Word over(Word f, Word b) {
    const float4 x = to_float(f), y = to_float(b);
    const float t = over_weight(x.w);
    return from_float(make_float4(over_channel(x.x, t, y.x), over_channel(x.y, t, y.y),
                                  over_channel(x.z, t, y.z), over_channel(x.w, t, y.w)));
  }
  HD static bool opaque(Word) { return false; }
};

template <>
struct Fmt<Rgba32f> {
  using Word = float4;
  static constexpr std::size_t kAlign = 16;
  template <bool Vec>
  HD static Word load(const void* base, std::int64_t i) {
    if constexpr (Vec) {
      return static_cast<const Word*>(base)[i];
    } else {
      const Rgba32f p = static_cast<const Rgba32f*>(base)[i];
      return make_float4(p.r, p.g, p.b, p.a);
    }
  }
  template <bool Vec>
  HD static void store(void* base, std::int64_t i, Word w) {
    if constexpr (Vec)
      static_cast<Word*>(base)[i] = w;
    else
      static_cast<Rgba32f*>(base)[i] = {w.x, w.y, w.z, w.w};
  }
  HD static float4 to_float(Word w) { return w; }
  HD static Word from_float(float4 c) { return c; }
  HD static Word over(Word f, Word b) {
    const float t = over_weight(f.w);
    return make_float4(over_channel(f.x, t, b.x), over_channel(f.y, t, b.y),
                       over_channel(f.z, t, b.z), over_channel(f.w, t, b.w));
  }
  // Not claimed: f + 0 * b can differ from f (f = -0, or b infinite).
  HD static bool opaque(Word) { return false; }
};

// --- launch geometry ----------------------------------------------------------------------------
//
// A block of 256 threads handles a tile of 1024 consecutive pixels, each thread 4 pixels 256 apart:
// every access of a warp is coalesced and each thread has 4 independent loads per input in flight.
// Blocks stride over tiles so any n fits the grid limit.
constexpr int kThreads = 256;
constexpr int kUnroll = 4;
constexpr std::int64_t kTile = kThreads * kUnroll;

unsigned grid_for(std::int64_t n) {
  const std::int64_t tiles = (n + kTile - 1) / kTile;
  return static_cast<unsigned>(std::min<std::int64_t>(tiles, 1 << 20));
}

bool aligned(const void* p, std::size_t a) {
  return reinterpret_cast<std::uintptr_t>(p) % a == 0;
}

// Where a launch runs: on the GPU (a stream), or emulated on the host thread by thread.
struct Exec {
  cudaStream_t stream = nullptr;
  bool host = false;
};

// Runs body(block, grid, thread) for every thread of the launch geometry of n pixels.
template <class Body>
void emulate(std::int64_t n, Body&& body) {
  const unsigned g = grid_for(n);
  for (unsigned b = 0; b < g; ++b)
    for (unsigned t = 0; t < static_cast<unsigned>(kThreads); ++t) body(b, g, t);
}

// --- tiles (TileMask): a block handles a tile of 32 x 32 pixels, each warp a row of it at a time,
// thread t the pixels of column t % 32 in rows t / 32, + 8, + 16 and + 24 of the tile: a warp's
// accesses are one row's 32 consecutive pixels. Blocks stride over tiles.
constexpr std::int64_t kSide = TileMask::kSide;
static_assert(kThreads % kSide == 0 && kSide * kSide % kThreads == 0);
constexpr int kTileRows = kThreads / static_cast<int>(kSide);           // rows at a time
constexpr int kTileSteps = static_cast<int>(kSide * kSide) / kThreads;  // per thread

struct TileGeom {
  std::int64_t width = 0, height = 0, tiles_x = 0, count = 0;
  static TileGeom of(std::int64_t width, std::int64_t height) {
    return TileGeom{width, height, TileMask::across(width), TileMask::count_for(width, height)};
  }
};

unsigned grid_for_tiles(std::int64_t tiles) {
  return static_cast<unsigned>(std::clamp<std::int64_t>(tiles, 1, 1 << 20));
}

// Where a range of pixels lies among an image's tiles: pixel i of the range is image pixel
// offset + i, the image `width` pixels and `tiles_x` tiles wide.
struct TileAt {
  std::int64_t offset = 0, width = 0, tiles_x = 0;
  static TileAt of(std::int64_t offset, std::int64_t width) {
    return TileAt{offset, width, TileMask::across(width)};
  }
};

// The tile (TileMask order) of range pixel i.
HD std::int64_t tile_of(const TileAt& at, std::int64_t i) {
  const std::uint64_t p = static_cast<std::uint64_t>(at.offset + i);
  std::uint64_t y, x;
  if (p <= 0xffffffffu && at.width <= 0xffffffff) {  // 32-bit division where it suffices
    const std::uint32_t w = static_cast<std::uint32_t>(at.width),
                        q = static_cast<std::uint32_t>(p) / w;
    y = q;
    x = static_cast<std::uint32_t>(p) - q * w;
  } else {
    y = p / static_cast<std::uint64_t>(at.width);
    x = p - y * static_cast<std::uint64_t>(at.width);
  }
  return static_cast<std::int64_t>((y / kSide) * static_cast<std::uint64_t>(at.tiles_x) +
                                   x / kSide);
}

// Calls f(i) for each pixel i of tile `tile` that `thread` handles, rows in increasing order.
template <class F>
HD void for_tile_pixels(const TileGeom& g, std::int64_t tile, unsigned thread, F&& f) {
  const std::int64_t x = (tile % g.tiles_x) * kSide + thread % kSide;
  if (x >= g.width) return;
  const std::int64_t y0 = (tile / g.tiles_x) * kSide + thread / kSide;
#pragma unroll
  for (int k = 0; k < kTileSteps; ++k) {
    const std::int64_t y = y0 + k * kTileRows;
    if (y < g.height) f(y * g.width + x);
  }
}

// Runs body(block, grid, thread) for every thread of the launch geometry of `tiles` tiles.
template <class Body>
void emulate_tiles(std::int64_t tiles, Body&& body) {
  const unsigned g = grid_for_tiles(tiles);
  for (unsigned b = 0; b < g; ++b)
    for (unsigned t = 0; t < static_cast<unsigned>(kThreads); ++t) body(b, g, t);
}

HD void add_count(int* count, int v) {
#ifdef __CUDA_ARCH__
  atomicAdd(count, v);
#else
  *count += v;
#endif
}

void check_launch(const char* what) {
  const cudaError_t e = cudaGetLastError();
  if (e != cudaSuccess) cuda_detail::throw_cuda_error(e, what, __FILE__, __LINE__);
}

// --- the fused round kernel
// -----------------------------------------------------------------------

constexpr int kMaxSources = 16;
struct SourceTable {
  const void* color[kMaxSources];
  const float* depth[kMaxSources];
  const std::uint8_t* tiles[kMaxSources];  // with acc_tiles: null where every tile may be active
  int nfront;  // sources [0, nfront) go in front of acc, [nfront, count) behind
  int count;
  // A tiled blend (TileSpan): the accumulator's flags (null: every source is read at every
  // pixel) and where the range lies among the tiles.
  std::uint8_t* acc_tiles;
  TileAt at;
};

// The sources (bit j) that may hold a fragment at pixel i of a blend's range: every source
// without tiles and those whose tile is not flagged 0. Where there are some, the accumulator's
// tile is flagged 1 (the blend may write a fragment there).
HD std::uint32_t sources_at(const SourceTable& t, std::int64_t i) {
  const std::int64_t tile = tile_of(t.at, i);
  std::uint32_t live = 0;
  for (int j = 0; j < t.count; ++j)
    if (!t.tiles[j] || t.tiles[j][tile]) live |= 1u << j;
  if (live && !t.acc_tiles[tile]) t.acc_tiles[tile] = 1;
  return live;
}

template <class P, bool Z, bool Vec>
HD void blend_sources_body(const SourceTable& t, void* acc_c, float* acc_z, std::int64_t n,
                           unsigned block, unsigned grid, unsigned thread) {
  using F = Fmt<P>;
  using W = typename F::Word;
  const std::uint32_t every = (1u << t.count) - 1;  // count <= kMaxSources < 32
  for (std::int64_t tile = block; tile * kTile < n; tile += grid) {
    const std::int64_t first = tile * kTile + thread;
    // The sources to blend at each of the thread's pixels (none past the range).
    std::uint32_t live[kUnroll];
#pragma unroll
    for (int u = 0; u < kUnroll; ++u) {
      const std::int64_t i = first + u * kThreads;
      live[u] = i >= n ? 0u : t.acc_tiles ? sources_at(t, i) : every;
    }
    W a[kUnroll] = {};
    float za[kUnroll] = {};
#pragma unroll
    for (int u = 0; u < kUnroll; ++u) {
      const std::int64_t i = first + u * kThreads;
      if (live[u]) {
        a[u] = F::template load<Vec>(acc_c, i);
        if constexpr (Z) za[u] = acc_z[i];
      }
    }
    for (int j = 0; j < t.count; ++j) {
      const bool front = j < t.nfront;
      const std::uint32_t bit = 1u << j;
      if constexpr (Z) {
        // blend_z(front=src, back=acc) takes the source where zs <= za; blend_z(front=acc,
        // back=src) keeps acc where za <= zs, so it takes the source where !(za <= zs).
        float zs[kUnroll] = {};
#pragma unroll
        for (int u = 0; u < kUnroll; ++u) {
          const std::int64_t i = first + u * kThreads;
          zs[u] = live[u] & bit ? t.depth[j][i] : 0.0f;
        }
#pragma unroll
        for (int u = 0; u < kUnroll; ++u) {
          const std::int64_t i = first + u * kThreads;
          if ((live[u] & bit) && (front ? front_wins(zs[u], za[u]) : !front_wins(za[u], zs[u]))) {
            a[u] = F::template load<Vec>(t.color[j], i);
            za[u] = zs[u];
          }
        }
      } else {
        W s[kUnroll] = {};
#pragma unroll
        for (int u = 0; u < kUnroll; ++u) {
          const std::int64_t i = first + u * kThreads;
          // Behind an opaque accumulator a source cannot change it (exact for rgba8 only).
          if ((live[u] & bit) && (front || !F::opaque(a[u])))
            s[u] = F::template load<Vec>(t.color[j], i);
        }
#pragma unroll
        for (int u = 0; u < kUnroll; ++u) {
          if (live[u] & bit) {
            if (front)
              a[u] = F::over(s[u], a[u]);
            else if (!F::opaque(a[u]))
              a[u] = F::over(a[u], s[u]);
          }
        }
      }
    }
#pragma unroll
    for (int u = 0; u < kUnroll; ++u) {
      const std::int64_t i = first + u * kThreads;
      if (live[u]) {
        F::template store<Vec>(acc_c, i, a[u]);
        if constexpr (Z) acc_z[i] = za[u];
      }
    }
  }
}

// The table travels as a __grid_constant__ parameter: indexed at run time without a local copy.
template <class P, bool Z, bool Vec>
__global__ void __launch_bounds__(kThreads)
    blend_sources_kernel(const __grid_constant__ SourceTable t, void* acc_c, float* acc_z,
                         std::int64_t n) {
  blend_sources_body<P, Z, Vec>(t, acc_c, acc_z, n, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class P, bool Z, bool Vec>
void run_sources(const Exec& x, const SourceTable& t, void* acc_c, float* acc_z, std::int64_t n) {
  if (x.host) {
    emulate(n, [&](unsigned b, unsigned g, unsigned th) {
      blend_sources_body<P, Z, Vec>(t, acc_c, acc_z, n, b, g, th);
    });
    return;
  }
  blend_sources_kernel<P, Z, Vec><<<grid_for(n), kThreads, 0, x.stream>>>(t, acc_c, acc_z, n);
  check_launch("blend kernel launch");
}

// Depth mode: the z-mode kernel's selections on depth alone (no colour travels).
HD void blend_depths_body(const SourceTable& t, float* acc_z, std::int64_t n, unsigned block,
                          unsigned grid, unsigned thread) {
  const std::int64_t stride = static_cast<std::int64_t>(grid) * kThreads;
  for (std::int64_t i = static_cast<std::int64_t>(block) * kThreads + thread; i < n; i += stride) {
    const std::uint32_t live = t.acc_tiles ? sources_at(t, i) : ~0u;
    if (!live) continue;
    float za = acc_z[i];
    for (int j = 0; j < t.count; ++j) {
      if (!(live & (1u << j))) continue;
      const float zs = t.depth[j][i];
      // blend_depth(src, acc) takes zs when zs <= za; blend_depth(acc, src) when !(za <= zs).
      if (j < t.nfront ? front_wins(zs, za) : !front_wins(za, zs)) za = zs;
    }
    acc_z[i] = za;
  }
}

__global__ void __launch_bounds__(kThreads)
    blend_depths_kernel(const __grid_constant__ SourceTable t, float* acc_z, std::int64_t n) {
  blend_depths_body(t, acc_z, n, blockIdx.x, gridDim.x, threadIdx.x);
}

void run_depths(const Exec& x, const SourceTable& t, float* acc_z, std::int64_t n) {
  if (x.host) {
    emulate(n,
            [&](unsigned b, unsigned g, unsigned th) { blend_depths_body(t, acc_z, n, b, g, th); });
    return;
  }
  blend_depths_kernel<<<grid_for(n), kThreads, 0, x.stream>>>(t, acc_z, n);
  check_launch("depth blend kernel launch");
}

template <class P>
void launch_sources(const Exec& x, Mode mode, const SourceTable& t, void* acc_c, float* acc_z,
                    std::int64_t n) {
  bool vec = aligned(acc_c, Fmt<P>::kAlign);
  for (int j = 0; j < t.count; ++j) vec = vec && aligned(t.color[j], Fmt<P>::kAlign);
  if (mode == Mode::z)
    vec ? run_sources<P, true, true>(x, t, acc_c, acc_z, n)
        : run_sources<P, true, false>(x, t, acc_c, acc_z, n);
  else
    vec ? run_sources<P, false, true>(x, t, acc_c, acc_z, n)
        : run_sources<P, false, false>(x, t, acc_c, acc_z, n);
}

void launch_table(const Exec& x, ColorFormat fmt, Mode mode, const SourceTable& t, void* acc_c,
                  float* acc_z, std::int64_t n) {
  if (mode == Mode::depth) return run_depths(x, t, acc_z, n);
  switch (fmt) {
    case ColorFormat::rgba8:
      return launch_sources<Rgba8>(x, mode, t, acc_c, acc_z, n);
    case ColorFormat::rgba16f:
      return launch_sources<Rgba16f>(x, mode, t, acc_c, acc_z, n);
    case ColorFormat::rgba32f:
      return launch_sources<Rgba32f>(x, mode, t, acc_c, acc_z, n);
  }
  throw Error("cuda blend: invalid colour format");
}

void blend_sources(const Exec& x, ColorFormat fmt, Mode mode, const BlendSource* front, int nfront,
                   const BlendSource* back, int nback, void* acc_color, float* acc_depth,
                   std::int64_t n, const TileSpan* tiles) {
  if (mode != Mode::z && mode != Mode::over && mode != Mode::depth)
    throw Error("cuda_blend_sources: mode " + std::string(to_string(mode)) + " has no kernel");
  if (n <= 0 || nfront + nback == 0) return;
  if (tiles && (!tiles->acc || tiles->width <= 0 || tiles->offset < 0))
    throw Error("cuda_blend_sources: tiles need the accumulator's flags and the image's width");
  // More sources than one kernel's table holds: consecutive launches over the same accumulator
  // apply them in the same order, so the result does not depend on the table size.
  SourceTable t{};
  auto start = [&] {
    t = SourceTable{};
    if (!tiles) return;
    t.acc_tiles = tiles->acc;
    t.at = TileAt::of(tiles->offset, tiles->width);
  };
  auto flush = [&] {
    if (t.count > 0) launch_table(x, fmt, mode, t, acc_color, acc_depth, n);
    start();
  };
  auto add = [&](const BlendSource& s) {
    if (t.count == kMaxSources) flush();
    t.color[t.count] = s.color;
    t.depth[t.count] = s.depth;
    t.tiles[t.count] = s.tiles;
    ++t.count;
  };
  start();
  for (int j = 0; j < nfront; ++j) {
    add(front[j]);
    t.nfront = t.count;
  }
  for (int j = 0; j < nback; ++j) add(back[j]);
  flush();
}

// --- the whole plan in one pass
// -------------------------------------------------------------------

constexpr int kMaxPassOps = kMaxPassRanks * (kMaxPassRanks - 1);
struct PassTable {
  const void* color[kMaxPassRanks];
  const float* depth[kMaxPassRanks];
  std::int64_t seg_end[kMaxPassRanks];        // segment s ends at seg_end[s]
  std::uint8_t seg_first[kMaxPassRanks + 1];  // its blends are [seg_first[s], seg_first[s + 1])
  std::uint8_t seg_result[kMaxPassRanks];     // the value holding its result
  std::uint8_t into[kMaxPassOps], from[kMaxPassOps], front[kMaxPassOps];
  std::uint8_t order[kMaxPassRanks];  // visibility order, front first (z and depth mode)
  int ranks, segments;
  const std::uint8_t* tiles[kMaxPassRanks];  // the tiled pass: each rank's TileMask, or null
  TileGeom geom;
};

// Over mode's load rule for float colour: no channel -0 (clear_negative_zeros_body's rule).
HD std::uint32_t without_negative_zeros(std::uint32_t w) {
  return w;  // rgba8
}
HD uint2 without_negative_zeros(uint2 w) {
  auto fix = [](std::uint32_t x) {
    if ((x & 0xffffu) == 0x8000u) x &= 0xffff0000u;
    if ((x >> 16) == 0x8000u) x &= 0xffffu;
    return x;
  };
  return make_uint2(fix(w.x), fix(w.y));
}
HD float4 without_negative_zeros(float4 w) {
  auto fix = [](float c) { return bits_of(c) == 0x80000000u ? 0.0f : c; };
  return make_float4(fix(w.x), fix(w.y), fix(w.z), fix(w.w));
}

// The per-rank values of the over pass. With R > 0 (the ranks known at compile time) they stay in
// registers: every index is resolved by selects over the R values. R = 0: an array indexed at run
// time (local memory), for any count up to kMaxPassRanks.
template <class W, int R>
struct PassValues {
  W v[R];
  HD W get(int i) const {
    W x = v[0];
#pragma unroll
    for (int r = 1; r < R; ++r)
      if (i == r) x = v[r];
    return x;
  }
  HD void set(int i, W x) {
#pragma unroll
    for (int r = 0; r < R; ++r)
      if (i == r) v[r] = x;
  }
};
template <class W>
struct PassValues<W, 0> {
  W v[kMaxPassRanks];
  HD W get(int i) const { return v[i]; }
  HD void set(int i, W x) { v[i] = x; }
};

// One value per rank, read where it lies and canonicalised as the load does, then the segment's
// blends in order. Over mode blends colour; z and depth mode run the same blends on depth alone,
// remembering whose fragment each value is, and read the winner's colour once at the end (a
// fragment's colour travels with its depth, and is empty where the depth is +infinity). Ranks
// whose bit in `active` is clear are empty here and not read (their tile is empty); `s` is the
// segment of the previous pixel of this thread, which must not lie after pixel i.
template <class P, Mode M, bool Vec, int R>
HD void pass_pixel(const PassTable& t, void* out_c, float* out_z, std::int64_t i, unsigned active,
                   int& s) {
  using F = Fmt<P>;
  using W = typename F::Word;
  const float inf = float_of(0x7f800000u);
  if constexpr (M == Mode::over) {
    while (s + 1 < t.segments && i >= t.seg_end[s]) ++s;
    const int b0 = t.seg_first[s], b1 = t.seg_first[s + 1], res = t.seg_result[s];
    PassValues<W, R> v;
    auto value = [&](int r) {
      return (active >> r) & 1u ? without_negative_zeros(F::template load<Vec>(t.color[r], i))
                                : W{};
    };
    if constexpr (R > 0) {
#pragma unroll
      for (int r = 0; r < R; ++r) v.v[r] = value(r);
    } else {
      for (int r = 0; r < t.ranks; ++r) v.v[r] = value(r);
    }
    // An empty value (of a rank empty here, or a blend of such) leaves the other side of a blend
    // as it is, over(0, b) = b and over(a, 0) = a exactly for canonical pixels (finite, no -0) in
    // every format, so those blends are skipped: `live` marks the values that may hold colour.
    unsigned live = active;
    for (int b = b0; b < b1; ++b) {
      const int a = t.into[b], f = t.from[b];
      if (!((live >> f) & 1u)) continue;
      if (!((live >> a) & 1u)) {
        v.set(a, v.get(f));
        live |= 1u << a;
        continue;
      }
      const W x = v.get(f), y = v.get(a);
      v.set(a, t.front[b] ? F::over(x, y) : F::over(y, x));
    }
    F::template store<Vec>(out_c, i, v.get(res));
    if (out_z) out_z[i] = inf;
  } else {
    // Every blend of the plan is a depth test between a front and a back run of visibility
    // positions, the front winning ties (front_wins), so the blends give the nearest depth and,
    // among equal ones, the front-most rank's fragment: a scan in visibility order keeping the
    // first of the strictly nearest. No per-rank array, so it stays in registers. An empty rank
    // (+infinity) never replaces a value, and where every value is +infinity the colour is empty
    // whoever holds it, so skipping empty ranks changes nothing.
    float best = inf;
    int who = t.order[0];
    for (int j = 0; j < t.ranks; ++j) {
      const int r = t.order[j];
      if (!((active >> r) & 1u)) continue;
      const float d = t.depth[r][i];
      const float z = d != d ? inf : d;  // NaN -> +infinity
      if (j == 0 || !front_wins(best, z)) best = z, who = r;
    }
    if (out_z) out_z[i] = best;
    if constexpr (M == Mode::z) {
      W c{};
      if (bits_of(best) != 0x7f800000u) c = F::template load<Vec>(t.color[who], i);
      F::template store<Vec>(out_c, i, c);
    }
  }
}

template <class P, Mode M, bool Vec, int R>
HD void plan_pass_body(const PassTable& t, void* out_c, float* out_z, std::int64_t n,
                       unsigned block, unsigned grid, unsigned thread) {
  const std::int64_t stride = static_cast<std::int64_t>(grid) * kThreads;
  int s = 0;  // the segment of pixel i (over mode), which only grows
  for (std::int64_t i = static_cast<std::int64_t>(block) * kThreads + thread; i < n; i += stride)
    pass_pixel<P, M, Vec, R>(t, out_c, out_z, i, ~0u, s);
}

// The same a tile at a time: a rank whose tile is flagged empty is not read in it, and a tile
// empty on every rank is written empty without reading anything.
template <class P, Mode M, bool Vec, int R>
HD void plan_pass_tiles_body(const PassTable& t, void* out_c, float* out_z, unsigned block,
                             unsigned grid, unsigned thread) {
  for (std::int64_t tile = block; tile < t.geom.count; tile += grid) {
    unsigned active = 0;
    for (int r = 0; r < t.ranks; ++r)
      if (!t.tiles[r] || t.tiles[r][tile] != 0) active |= 1u << r;
    int s = 0;
    for_tile_pixels(t.geom, tile, thread, [&](std::int64_t i) {
      pass_pixel<P, M, Vec, R>(t, out_c, out_z, i, active, s);
    });
  }
}

template <class P, Mode M, bool Vec, int R>
__global__ void __launch_bounds__(kThreads)
    plan_pass_kernel(const __grid_constant__ PassTable t, void* out_c, float* out_z,
                     std::int64_t n) {
  plan_pass_body<P, M, Vec, R>(t, out_c, out_z, n, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class P, Mode M, bool Vec, int R>
__global__ void __launch_bounds__(kThreads)
    plan_pass_tiles_kernel(const __grid_constant__ PassTable t, void* out_c, float* out_z) {
  plan_pass_tiles_body<P, M, Vec, R>(t, out_c, out_z, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class P, Mode M, bool Vec, int R = 0>
void run_plan_pass(const Exec& x, const PassTable& t, void* out_c, float* out_z, std::int64_t n) {
  if (t.geom.count > 0) {
    if (x.host) {
      emulate_tiles(t.geom.count, [&](unsigned b, unsigned g, unsigned th) {
        plan_pass_tiles_body<P, M, Vec, R>(t, out_c, out_z, b, g, th);
      });
      return;
    }
    plan_pass_tiles_kernel<P, M, Vec, R>
        <<<grid_for_tiles(t.geom.count), kThreads, 0, x.stream>>>(t, out_c, out_z);
    check_launch("tiled plan pass kernel launch");
    return;
  }
  if (x.host) {
    emulate(n, [&](unsigned b, unsigned g, unsigned th) {
      plan_pass_body<P, M, Vec, R>(t, out_c, out_z, n, b, g, th);
    });
    return;
  }
  plan_pass_kernel<P, M, Vec, R><<<grid_for(n), kThreads, 0, x.stream>>>(t, out_c, out_z, n);
  check_launch("plan pass kernel launch");
}

// Over mode with aligned planes and 2 to 8 ranks keeps the ranks' values in registers (R): in the
// array they take 64, 128 or 256 bytes of local memory a thread (rgba8, rgba16f, rgba32f), and 4
// ranks of rgba32f took 0.6 of the time in registers. Other counts and unaligned planes take the
// array.
template <class P>
void run_over_pass(const Exec& x, const PassTable& t, void* out_c, float* out_z, std::int64_t n,
                   bool vec) {
  if (!vec) return run_plan_pass<P, Mode::over, false>(x, t, out_c, out_z, n);
  switch (t.ranks) {
    case 2:
      return run_plan_pass<P, Mode::over, true, 2>(x, t, out_c, out_z, n);
    case 3:
      return run_plan_pass<P, Mode::over, true, 3>(x, t, out_c, out_z, n);
    case 4:
      return run_plan_pass<P, Mode::over, true, 4>(x, t, out_c, out_z, n);
    case 5:
      return run_plan_pass<P, Mode::over, true, 5>(x, t, out_c, out_z, n);
    case 6:
      return run_plan_pass<P, Mode::over, true, 6>(x, t, out_c, out_z, n);
    case 7:
      return run_plan_pass<P, Mode::over, true, 7>(x, t, out_c, out_z, n);
    case 8:
      return run_plan_pass<P, Mode::over, true, 8>(x, t, out_c, out_z, n);
    default:
      return run_plan_pass<P, Mode::over, true>(x, t, out_c, out_z, n);
  }
}

template <class P>
void launch_plan_pass(const Exec& x, Mode mode, const PassTable& t, void* out_c, float* out_z,
                      std::int64_t n) {
  bool vec = mode == Mode::depth || aligned(out_c, Fmt<P>::kAlign);
  for (int r = 0; r < t.ranks && mode != Mode::depth; ++r)
    vec = vec && aligned(t.color[r], Fmt<P>::kAlign);
  switch (mode) {
    case Mode::over:
      return run_over_pass<P>(x, t, out_c, out_z, n, vec);
    case Mode::z:
      return vec ? run_plan_pass<P, Mode::z, true>(x, t, out_c, out_z, n)
                 : run_plan_pass<P, Mode::z, false>(x, t, out_c, out_z, n);
    case Mode::depth:
      return run_plan_pass<Rgba8, Mode::depth, true>(x, t, nullptr, out_z, n);
  }
  throw Error("cuda plan pass: mode " + std::string(to_string(mode)) + " has no kernel");
}

void plan_pass(const Exec& x, ColorFormat fmt, Mode mode, const PlanProgram& prog,
               const BlendSource* sources, void* out_color, float* out_depth, std::int64_t n,
               const std::uint8_t* const* tiles, std::int64_t width) {
  if (n <= 0) return;
  if (tiles && (width <= 0 || n % width != 0))
    throw Error("cuda plan pass: tiles need the image's width (" + std::to_string(width) +
                " does not divide " + std::to_string(n) + " pixels)");
  if (prog.ranks < 1 || prog.ranks > kMaxPassRanks)
    throw Error("cuda plan pass: " + std::to_string(prog.ranks) + " ranks (at most " +
                std::to_string(kMaxPassRanks) + ")");
  if (prog.segments.empty() || prog.segments.size() > kMaxPassRanks ||
      prog.segments.back().pixels.end != n)
    throw Error("cuda plan pass: the program does not cover the image's " + std::to_string(n) +
                " pixels in at most " + std::to_string(kMaxPassRanks) + " segments");
  if (mode == Mode::depth ? out_depth == nullptr : out_color == nullptr)
    throw Error("cuda plan pass: no output plane");
  PassTable t{};
  t.ranks = prog.ranks;
  t.segments = static_cast<int>(prog.segments.size());
  for (int r = 0; r < prog.ranks; ++r) {
    t.color[r] = sources[r].color;
    t.depth[r] = sources[r].depth;
  }
  int op = 0;
  for (std::size_t s = 0; s < prog.segments.size(); ++s) {
    const PlanProgram::Segment& seg = prog.segments[s];
    t.seg_end[s] = seg.pixels.end;
    t.seg_first[s] = static_cast<std::uint8_t>(op);
    t.seg_result[s] = static_cast<std::uint8_t>(seg.result);
    if (static_cast<int>(seg.blends.size()) > prog.ranks - 1)
      throw Error("cuda plan pass: a segment has more blends than ranks");
    for (const PlanProgram::Blend& b : seg.blends) {
      t.into[op] = static_cast<std::uint8_t>(b.into);
      t.from[op] = static_cast<std::uint8_t>(b.from);
      t.front[op] = b.front ? 1 : 0;
      ++op;
    }
  }
  t.seg_first[prog.segments.size()] = static_cast<std::uint8_t>(op);
  if (static_cast<int>(prog.order.size()) != prog.ranks)
    throw Error("cuda plan pass: the program has no visibility order of its ranks");
  for (int j = 0; j < prog.ranks; ++j) t.order[j] = static_cast<std::uint8_t>(prog.order[j]);
  if (tiles) {
    t.geom = TileGeom::of(width, n / width);
    for (int r = 0; r < prog.ranks; ++r) t.tiles[r] = tiles[r];
  }
  switch (fmt) {
    case ColorFormat::rgba8:
      return launch_plan_pass<Rgba8>(x, mode, t, out_color, out_depth, n);
    case ColorFormat::rgba16f:
      return launch_plan_pass<Rgba16f>(x, mode, t, out_color, out_depth, n);
    case ColorFormat::rgba32f:
      return launch_plan_pass<Rgba32f>(x, mode, t, out_color, out_depth, n);
  }
  throw Error("cuda plan pass: invalid colour format");
}

// --- pairwise blends (out may differ from both inputs)
// ---------------------------------------------

template <class P, bool Z, bool Vec>
HD void blend_pair_body(const void* cf, const float* zf, const void* cb, const float* zb, void* co,
                        float* zo, std::int64_t n, unsigned block, unsigned grid, unsigned thread) {
  using F = Fmt<P>;
  using W = typename F::Word;
  for (std::int64_t tile = block; tile * kTile < n; tile += grid) {
    const std::int64_t first = tile * kTile + thread;
    if constexpr (Z) {
      float a[kUnroll] = {}, b[kUnroll] = {};
#pragma unroll
      for (int u = 0; u < kUnroll; ++u) {
        const std::int64_t i = first + u * kThreads;
        if (i < n) a[u] = zf[i], b[u] = zb[i];
      }
      W c[kUnroll] = {};
#pragma unroll
      for (int u = 0; u < kUnroll; ++u) {
        const std::int64_t i = first + u * kThreads;
        if (i < n) c[u] = F::template load<Vec>(front_wins(a[u], b[u]) ? cf : cb, i);
      }
#pragma unroll
      for (int u = 0; u < kUnroll; ++u) {
        const std::int64_t i = first + u * kThreads;
        if (i < n) {
          F::template store<Vec>(co, i, c[u]);
          zo[i] = nearer_depth(a[u], b[u]);
        }
      }
    } else {
      W f[kUnroll] = {}, b[kUnroll] = {};
#pragma unroll
      for (int u = 0; u < kUnroll; ++u) {
        const std::int64_t i = first + u * kThreads;
        if (i < n) f[u] = F::template load<Vec>(cf, i), b[u] = F::template load<Vec>(cb, i);
      }
#pragma unroll
      for (int u = 0; u < kUnroll; ++u) {
        const std::int64_t i = first + u * kThreads;
        if (i < n) F::template store<Vec>(co, i, F::over(f[u], b[u]));
      }
    }
  }
}

template <class P, bool Z, bool Vec>
__global__ void __launch_bounds__(kThreads)
    blend_pair_kernel(const void* cf, const float* zf, const void* cb, const float* zb, void* co,
                      float* zo, std::int64_t n) {
  blend_pair_body<P, Z, Vec>(cf, zf, cb, zb, co, zo, n, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class P, bool Z, bool Vec>
void run_pair(const Exec& x, const void* cf, const float* zf, const void* cb, const float* zb,
              void* co, float* zo, std::int64_t n) {
  if (x.host) {
    emulate(n, [&](unsigned b, unsigned g, unsigned th) {
      blend_pair_body<P, Z, Vec>(cf, zf, cb, zb, co, zo, n, b, g, th);
    });
    return;
  }
  blend_pair_kernel<P, Z, Vec><<<grid_for(n), kThreads, 0, x.stream>>>(cf, zf, cb, zb, co, zo, n);
  check_launch("blend kernel launch");
}

template <class P>
void launch_pair(const Exec& x, bool z, const void* cf, const float* zf, const void* cb,
                 const float* zb, void* co, float* zo, std::int64_t n) {
  const std::size_t a = Fmt<P>::kAlign;
  const bool vec = aligned(cf, a) && aligned(cb, a) && aligned(co, a);
  if (z)
    vec ? run_pair<P, true, true>(x, cf, zf, cb, zb, co, zo, n)
        : run_pair<P, true, false>(x, cf, zf, cb, zb, co, zo, n);
  else
    vec ? run_pair<P, false, true>(x, cf, zf, cb, zb, co, zo, n)
        : run_pair<P, false, false>(x, cf, zf, cb, zb, co, zo, n);
}

void blend_pair(const Exec& x, ColorFormat fmt, bool z, const void* cf, const float* zf,
                const void* cb, const float* zb, void* co, float* zo, std::int64_t n) {
  if (n <= 0) return;
  switch (fmt) {
    case ColorFormat::rgba8:
      return launch_pair<Rgba8>(x, z, cf, zf, cb, zb, co, zo, n);
    case ColorFormat::rgba16f:
      return launch_pair<Rgba16f>(x, z, cf, zf, cb, zb, co, zo, n);
    case ColorFormat::rgba32f:
      return launch_pair<Rgba32f>(x, z, cf, zf, cb, zb, co, zo, n);
  }
  throw Error("cuda blend: invalid colour format");
}

// --- conversions
// -------------------------------------------------------------------------------------

template <class From, class To, bool Vec>
HD void convert_body(const void* src, void* dst, std::int64_t n, unsigned block, unsigned grid,
                     unsigned thread) {
  for (std::int64_t tile = block; tile * kTile < n; tile += grid) {
    const std::int64_t first = tile * kTile + thread;
    typename Fmt<From>::Word w[kUnroll] = {};
#pragma unroll
    for (int u = 0; u < kUnroll; ++u) {
      const std::int64_t i = first + u * kThreads;
      if (i < n) w[u] = Fmt<From>::template load<Vec>(src, i);
    }
#pragma unroll
    for (int u = 0; u < kUnroll; ++u) {
      const std::int64_t i = first + u * kThreads;
      if (i < n)
        Fmt<To>::template store<Vec>(dst, i, Fmt<To>::from_float(Fmt<From>::to_float(w[u])));
    }
  }
}

template <class From, class To, bool Vec>
__global__ void __launch_bounds__(kThreads)
    convert_kernel(const void* src, void* dst, std::int64_t n) {
  convert_body<From, To, Vec>(src, dst, n, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class From, class To, bool Vec>
void run_convert(const Exec& x, const void* src, void* dst, std::int64_t n) {
  if (x.host) {
    emulate(n, [&](unsigned b, unsigned g, unsigned th) {
      convert_body<From, To, Vec>(src, dst, n, b, g, th);
    });
    return;
  }
  convert_kernel<From, To, Vec><<<grid_for(n), kThreads, 0, x.stream>>>(src, dst, n);
  check_launch("convert kernel launch");
}

template <class From, class To>
void launch_convert(const Exec& x, const void* src, void* dst, std::int64_t n) {
  if (aligned(src, Fmt<From>::kAlign) && aligned(dst, Fmt<To>::kAlign))
    run_convert<From, To, true>(x, src, dst, n);
  else
    run_convert<From, To, false>(x, src, dst, n);
}

template <class From>
void launch_convert_to(const Exec& x, ColorFormat to, const void* src, void* dst, std::int64_t n) {
  switch (to) {
    case ColorFormat::rgba8:
      return launch_convert<From, Rgba8>(x, src, dst, n);
    case ColorFormat::rgba16f:
      return launch_convert<From, Rgba16f>(x, src, dst, n);
    case ColorFormat::rgba32f:
      return launch_convert<From, Rgba32f>(x, src, dst, n);
  }
  throw Error("cuda convert: invalid colour format");
}

void convert_color(const Exec& x, ColorFormat from, const void* src, ColorFormat to, void* dst,
                   std::int64_t n) {
  if (n <= 0) return;
  if (from == to) {
    if (src == dst) return;
    const std::size_t bytes = static_cast<std::size_t>(n) * bytes_per_pixel(to);
    if (x.host)
      std::memmove(dst, src, bytes);
    else
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(dst, src, bytes, cudaMemcpyDefault, x.stream));
    return;
  }
  switch (from) {
    case ColorFormat::rgba8:
      return launch_convert_to<Rgba8>(x, to, src, dst, n);
    case ColorFormat::rgba16f:
      return launch_convert_to<Rgba16f>(x, to, src, dst, n);
    case ColorFormat::rgba32f:
      return launch_convert_to<Rgba32f>(x, to, src, dst, n);
  }
  throw Error("cuda convert: invalid colour format");
}

// --- depth planes
// --------------------------------------------------------------------------------------

// Pixel i's colour (bpp bytes a pixel, a multiple of 4, the plane 4-byte aligned) becomes 0.
HD void clear_colour(void* color, std::size_t bpp, std::int64_t i) {
  auto* w = reinterpret_cast<std::uint32_t*>(static_cast<std::byte*>(color) +
                                             static_cast<std::size_t>(i) * bpp);
  for (std::size_t k = 0; k < bpp / 4; ++k) w[k] = 0;
}

// dst[i] = src[i], NaN as +infinity. With `clear` (bpp bytes of colour a pixel, 4, 8 or 16, the
// plane aligned to 4 bytes), the colour of every pixel whose depth is then +infinity (no fragment)
// becomes 0, as the CPU load leaves it; other pixels' colour is not touched.
HD void copy_depth_body(const float* src, float* dst, void* clear, std::size_t bpp, std::int64_t n,
                        unsigned block, unsigned grid, unsigned thread) {
  const std::int64_t stride = static_cast<std::int64_t>(grid) * kThreads;
  for (std::int64_t i = static_cast<std::int64_t>(block) * kThreads + thread; i < n; i += stride) {
    const float z = src[i];
    const float out = z != z ? float_of(0x7f800000u) : z;  // NaN -> +infinity
    dst[i] = out;
    if (clear && bits_of(out) == 0x7f800000u) clear_colour(clear, bpp, i);
  }
}

// No float colour channel -0 (it becomes +0), as the CPU load leaves over mode's pixels; channels
// already canonical are not written. `half`: rgba16f's 16-bit channels, else rgba32f's.
HD void clear_negative_zeros_body(void* color, bool half, std::int64_t n, unsigned block,
                                  unsigned grid, unsigned thread) {
  const std::int64_t stride = static_cast<std::int64_t>(grid) * kThreads;
  for (std::int64_t i = static_cast<std::int64_t>(block) * kThreads + thread; i < n; i += stride) {
    if (half) {
      auto* c = static_cast<std::uint16_t*>(color) + 4 * i;
      for (int k = 0; k < 4; ++k)
        if (c[k] == 0x8000u) c[k] = 0;
    } else {
      auto* c = static_cast<std::uint32_t*>(color) + 4 * i;
      for (int k = 0; k < 4; ++k)
        if (c[k] == 0x80000000u) c[k] = 0;
    }
  }
}

__global__ void __launch_bounds__(kThreads)
    clear_negative_zeros_kernel(void* color, bool half, std::int64_t n) {
  clear_negative_zeros_body(color, half, n, blockIdx.x, gridDim.x, threadIdx.x);
}

__global__ void __launch_bounds__(kThreads)
    copy_depth_kernel(const float* src, float* dst, void* clear, std::size_t bpp, std::int64_t n) {
  copy_depth_body(src, dst, clear, bpp, n, blockIdx.x, gridDim.x, threadIdx.x);
}

// cuda_copy_tiles: pixel i copied from src, or written empty where its tile is flagged 0.
HD void copy_tiles_body(const void* src_c, const float* src_z, std::size_t bpp,
                        const std::uint8_t* tiles, const TileAt& at, void* dst_c, float* dst_z,
                        std::int64_t n, unsigned block, unsigned grid, unsigned thread) {
  const std::int64_t stride = static_cast<std::int64_t>(grid) * kThreads;
  const std::size_t words = bpp / 4;
  for (std::int64_t i = static_cast<std::int64_t>(block) * kThreads + thread; i < n; i += stride) {
    if (!tiles[tile_of(at, i)]) {
      if (dst_c) clear_colour(dst_c, bpp, i);
      if (dst_z) dst_z[i] = float_of(0x7f800000u);
      continue;
    }
    if (dst_c) {
      const auto* s = reinterpret_cast<const std::uint32_t*>(static_cast<const std::byte*>(src_c) +
                                                             static_cast<std::size_t>(i) * bpp);
      auto* d = reinterpret_cast<std::uint32_t*>(static_cast<std::byte*>(dst_c) +
                                                 static_cast<std::size_t>(i) * bpp);
      for (std::size_t k = 0; k < words; ++k) d[k] = s[k];
    }
    if (dst_z) dst_z[i] = src_z[i];
  }
}

__global__ void __launch_bounds__(kThreads)
    copy_tiles_kernel(const void* src_c, const float* src_z, std::size_t bpp,
                      const std::uint8_t* tiles, const TileAt at, void* dst_c, float* dst_z,
                      std::int64_t n) {
  copy_tiles_body(src_c, src_z, bpp, tiles, at, dst_c, dst_z, n, blockIdx.x, gridDim.x,
                  threadIdx.x);
}

void copy_tiles(const Exec& x, const void* src_c, const float* src_z, std::size_t bpp,
                const std::uint8_t* tiles, std::int64_t offset, std::int64_t width, void* dst_c,
                float* dst_z, std::int64_t n) {
  if (n <= 0) return;
  if (!tiles || width <= 0 || offset < 0)
    throw Error("cuda_copy_tiles: needs the tiles' flags and the image's width");
  const TileAt at = TileAt::of(offset, width);
  if (x.host) {
    emulate(n, [&](unsigned b, unsigned g, unsigned th) {
      copy_tiles_body(src_c, src_z, bpp, tiles, at, dst_c, dst_z, n, b, g, th);
    });
    return;
  }
  copy_tiles_kernel<<<grid_for(n), kThreads, 0, x.stream>>>(src_c, src_z, bpp, tiles, at, dst_c,
                                                            dst_z, n);
  check_launch("tile copy kernel launch");
}

__global__ void __launch_bounds__(kThreads) fill_depth_kernel(float* dst, float v, std::int64_t n) {
  const std::int64_t stride = static_cast<std::int64_t>(gridDim.x) * kThreads;
  for (std::int64_t i = static_cast<std::int64_t>(blockIdx.x) * kThreads + threadIdx.x; i < n;
       i += stride)
    dst[i] = v;
}

// Whether pixel q (four channel words W: float or half bits) has a NaN or infinite channel, its
// exponent bits `Exp` all ones.
template <class W, W Exp>
HD bool nonfinite_pixel(const W* q) {
  return (q[0] & Exp) == Exp || (q[1] & Exp) == Exp || (q[2] & Exp) == Exp || (q[3] & Exp) == Exp;
}

// Pixels with a NaN or infinite channel (nonfinite_pixel), counted into *count.
template <class W, W Exp>
__global__ void __launch_bounds__(kThreads)
    nonfinite_kernel(const W* c, std::int64_t n, int* count) {
  const std::int64_t stride = static_cast<std::int64_t>(gridDim.x) * kThreads;
  int bad = 0;
  for (std::int64_t i = static_cast<std::int64_t>(blockIdx.x) * kThreads + threadIdx.x; i < n;
       i += stride) {
    bad += nonfinite_pixel<W, Exp>(c + 4 * i);
  }
  if (bad) atomicAdd(count, bad);
}

// --- tile activity (TileMask) ------------------------------------------------------------------

// Whether a colour word holds anything but zero channels (+0 or -0): over mode's fragment.
HD bool holds_colour(std::uint32_t w) {
  return w != 0;  // rgba8
}
HD bool holds_colour(uint2 w) {
  return ((w.x | w.y) & 0x7fff7fffu) != 0;
}
HD bool holds_colour(float4 w) {
  return ((bits_of(w.x) | bits_of(w.y) | bits_of(w.z) | bits_of(w.w)) & 0x7fffffffu) != 0;
}

// Whether no channel of a colour word is NaN or infinite.
HD bool finite_colour(std::uint32_t) {
  return true;  // rgba8
}
HD bool finite_colour(uint2 w) {
  auto fin = [](std::uint32_t h) { return (h & 0x7c00u) != 0x7c00u; };
  return fin(w.x) && fin(w.x >> 16) && fin(w.y) && fin(w.y >> 16);
}
HD bool finite_colour(float4 w) {
  auto fin = [](float c) { return (bits_of(c) & 0x7f800000u) != 0x7f800000u; };
  return fin(w.x) && fin(w.y) && fin(w.z) && fin(w.w);
}

// tiles[t] = 1 for every tile holding a fragment (the caller zeroed them): in z and depth mode a
// depth that is neither NaN nor +infinity, in over mode a colour channel other than +-0; in z
// mode also a NaN or infinite colour channel (an error the pass's check must see). With cc / cz
// the pixels are copied there as they are.
template <class P, Mode M, bool Vec>
HD void find_tiles_body(const TileGeom g, const void* color, const float* depth,
                        std::uint8_t* tiles, void* cc, float* cz, unsigned block, unsigned grid,
                        unsigned thread) {
  using F = Fmt<P>;
  for (std::int64_t tile = block; tile < g.count; tile += grid) {
    bool any = false;
    for_tile_pixels(g, tile, thread, [&](std::int64_t i) {
      if constexpr (M == Mode::over) {
        const auto w = F::template load<Vec>(color, i);
        any = any || holds_colour(w);
        if (cc) F::template store<Vec>(cc, i, w);
      } else {
        const float z = depth[i];
        any = any || (z == z && bits_of(z) != 0x7f800000u);
        if (cz) cz[i] = z;
        if constexpr (M == Mode::z) {
          // Non-finite colour counts too, so that the check of the pass finds it in any pixel.
          const auto w = F::template load<Vec>(color, i);
          any = any || !finite_colour(w);
          if (cc) F::template store<Vec>(cc, i, w);
        }
      }
    });
    if (any) tiles[tile] = 1;
  }
}

template <class P, Mode M, bool Vec>
__global__ void __launch_bounds__(kThreads)
    find_tiles_kernel(const TileGeom g, const void* color, const float* depth, std::uint8_t* tiles,
                      void* cc, float* cz) {
  find_tiles_body<P, M, Vec>(g, color, depth, tiles, cc, cz, blockIdx.x, gridDim.x, threadIdx.x);
}

template <class P, Mode M, bool Vec>
void run_find_tiles(const Exec& x, const TileGeom& g, const void* color, const float* depth,
                    std::uint8_t* tiles, void* cc, float* cz) {
  if (x.host) {
    emulate_tiles(g.count, [&](unsigned b, unsigned gr, unsigned th) {
      find_tiles_body<P, M, Vec>(g, color, depth, tiles, cc, cz, b, gr, th);
    });
    return;
  }
  find_tiles_kernel<P, M, Vec>
      <<<grid_for_tiles(g.count), kThreads, 0, x.stream>>>(g, color, depth, tiles, cc, cz);
  check_launch("tile activity kernel launch");
}

template <class P>
void launch_find_tiles(const Exec& x, Mode mode, const TileGeom& g, const void* color,
                       const float* depth, std::uint8_t* tiles, void* cc, float* cz) {
  const bool vec = aligned(color, Fmt<P>::kAlign) && aligned(cc, Fmt<P>::kAlign);
  switch (mode) {
    case Mode::over:
      return vec ? run_find_tiles<P, Mode::over, true>(x, g, color, depth, tiles, cc, cz)
                 : run_find_tiles<P, Mode::over, false>(x, g, color, depth, tiles, cc, cz);
    case Mode::z:
      return vec ? run_find_tiles<P, Mode::z, true>(x, g, color, depth, tiles, cc, cz)
                 : run_find_tiles<P, Mode::z, false>(x, g, color, depth, tiles, cc, cz);
    case Mode::depth:
      return run_find_tiles<Rgba8, Mode::depth, true>(x, g, nullptr, depth, tiles, nullptr, cz);
  }
  throw Error("cuda tile activity: mode " + std::string(to_string(mode)) + " has no kernel");
}

void find_tiles(const Exec& x, ColorFormat fmt, Mode mode, const void* color, const float* depth,
                std::int64_t width, std::int64_t height, std::uint8_t* tiles, void* copy_color,
                float* copy_depth) {
  const TileGeom g = TileGeom::of(width, height);
  if (g.count <= 0) return;
  if (x.host)
    std::memset(tiles, 0, static_cast<std::size_t>(g.count));
  else
    NUMACOMP_CUDA_CHECK(cudaMemsetAsync(tiles, 0, static_cast<std::size_t>(g.count), x.stream));
  switch (fmt) {
    case ColorFormat::rgba8:
      return launch_find_tiles<Rgba8>(x, mode, g, color, depth, tiles, copy_color, copy_depth);
    case ColorFormat::rgba16f:
      return launch_find_tiles<Rgba16f>(x, mode, g, color, depth, tiles, copy_color, copy_depth);
    case ColorFormat::rgba32f:
      return launch_find_tiles<Rgba32f>(x, mode, g, color, depth, tiles, copy_color, copy_depth);
  }
  throw Error("cuda tile activity: invalid colour format");
}

// Every pixel of a tile flagged empty becomes empty: colour 0 (clear_colour), depth +infinity.
HD void clear_empty_tiles_body(const TileGeom g, void* color, std::size_t bpp, float* depth,
                               const std::uint8_t* tiles, unsigned block, unsigned grid,
                               unsigned thread) {
  for (std::int64_t tile = block; tile < g.count; tile += grid) {
    if (tiles[tile] != 0) continue;
    for_tile_pixels(g, tile, thread, [&](std::int64_t i) {
      if (color) clear_colour(color, bpp, i);
      if (depth) depth[i] = float_of(0x7f800000u);
    });
  }
}

__global__ void __launch_bounds__(kThreads)
    clear_empty_tiles_kernel(const TileGeom g, void* color, std::size_t bpp, float* depth,
                             const std::uint8_t* tiles) {
  clear_empty_tiles_body(g, color, bpp, depth, tiles, blockIdx.x, gridDim.x, threadIdx.x);
}

// Pixels with a NaN or infinite channel among those of tiles not flagged empty (all, without
// tiles), added to *count; W and Exp as nonfinite_kernel's.
template <class W, W Exp>
HD void nonfinite_tiles_body(const TileGeom g, const W* c, const std::uint8_t* tiles, int* count,
                             unsigned block, unsigned grid, unsigned thread) {
  int bad = 0;
  for (std::int64_t tile = block; tile < g.count; tile += grid) {
    if (tiles && tiles[tile] == 0) continue;
    for_tile_pixels(g, tile, thread,
                    [&](std::int64_t i) { bad += nonfinite_pixel<W, Exp>(c + 4 * i); });
  }
  if (bad) add_count(count, bad);
}

template <class W, W Exp>
__global__ void __launch_bounds__(kThreads)
    nonfinite_tiles_kernel(const TileGeom g, const W* c, const std::uint8_t* tiles, int* count) {
  nonfinite_tiles_body<W, Exp>(g, c, tiles, count, blockIdx.x, gridDim.x, threadIdx.x);
}

void count_nonfinite_tiles(const Exec& x, ColorFormat fmt, const void* color, std::int64_t width,
                           std::int64_t height, const std::uint8_t* tiles, int* count) {
  const TileGeom g = TileGeom::of(width, height);
  if (g.count <= 0 || fmt == ColorFormat::rgba8) return;
  const bool half = fmt == ColorFormat::rgba16f;
  if (x.host) {
    emulate_tiles(g.count, [&](unsigned b, unsigned gr, unsigned th) {
      if (half)
        nonfinite_tiles_body<std::uint16_t, 0x7c00>(g, static_cast<const std::uint16_t*>(color),
                                                    tiles, count, b, gr, th);
      else
        nonfinite_tiles_body<std::uint32_t, 0x7f800000u>(
            g, static_cast<const std::uint32_t*>(color), tiles, count, b, gr, th);
    });
    return;
  }
  const unsigned grid = grid_for_tiles(g.count);
  if (half)
    nonfinite_tiles_kernel<std::uint16_t, 0x7c00><<<grid, kThreads, 0, x.stream>>>(
        g, static_cast<const std::uint16_t*>(color), tiles, count);
  else
    nonfinite_tiles_kernel<std::uint32_t, 0x7f800000u><<<grid, kThreads, 0, x.stream>>>(
        g, static_cast<const std::uint32_t*>(color), tiles, count);
  check_launch("non-finite check kernel launch");
}

constexpr Exec on_host{nullptr, true};

}  // namespace

void cuda_blend_over(ColorFormat fmt, const void* front, const void* back, void* out,
                     std::int64_t n, cudaStream_t stream) {
  blend_pair(Exec{stream}, fmt, false, front, nullptr, back, nullptr, out, nullptr, n);
}

void cuda_blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
                  void* cout, float* zout, std::int64_t n, cudaStream_t stream) {
  blend_pair(Exec{stream}, fmt, true, cf, zf, cb, zb, cout, zout, n);
}

void cuda_blend_sources(ColorFormat fmt, Mode mode, const BlendSource* front, int nfront,
                        const BlendSource* back, int nback, void* acc_color, float* acc_depth,
                        std::int64_t n, cudaStream_t stream, const TileSpan* tiles) {
  blend_sources(Exec{stream}, fmt, mode, front, nfront, back, nback, acc_color, acc_depth, n,
                tiles);
}

void cuda_copy_tiles(const void* src_color, const float* src_depth, std::size_t bpp,
                     const std::uint8_t* tiles, std::int64_t offset, std::int64_t width,
                     void* dst_color, float* dst_depth, std::int64_t n, cudaStream_t stream) {
  copy_tiles(Exec{stream}, src_color, src_depth, bpp, tiles, offset, width, dst_color, dst_depth,
             n);
}

void cuda_plan_pass(ColorFormat fmt, Mode mode, const PlanProgram& program,
                    const BlendSource* sources, void* out_color, float* out_depth, std::int64_t n,
                    cudaStream_t stream, const std::uint8_t* const* tiles, std::int64_t width) {
  plan_pass(Exec{stream}, fmt, mode, program, sources, out_color, out_depth, n, tiles, width);
}

void cuda_convert_color(ColorFormat from, const void* src, ColorFormat to, void* dst,
                        std::int64_t n, cudaStream_t stream) {
  convert_color(Exec{stream}, from, src, to, dst, n);
}

void cuda_copy_depth(const float* src, float* dst, std::int64_t n, cudaStream_t stream,
                     void* clear_color, ColorFormat fmt) {
  if (n <= 0) return;
  copy_depth_kernel<<<grid_for(n), kThreads, 0, stream>>>(src, dst, clear_color,
                                                          bytes_per_pixel(fmt), n);
  check_launch("depth copy kernel launch");
}

void cuda_clear_negative_zeros(ColorFormat fmt, void* color, std::int64_t n, cudaStream_t stream) {
  if (n <= 0 || fmt == ColorFormat::rgba8) return;
  clear_negative_zeros_kernel<<<grid_for(n), kThreads, 0, stream>>>(color,
                                                                    fmt == ColorFormat::rgba16f, n);
  check_launch("negative-zero kernel launch");
}

void cuda_fill_depth(float* dst, float value, std::int64_t n, cudaStream_t stream) {
  if (n <= 0) return;
  fill_depth_kernel<<<grid_for(n), kThreads, 0, stream>>>(dst, value, n);
  check_launch("depth fill kernel launch");
}

void cuda_count_nonfinite(ColorFormat fmt, const void* color, std::int64_t n, int* count,
                          cudaStream_t stream, const std::uint8_t* tiles, std::int64_t width) {
  NUMACOMP_CUDA_CHECK(cudaMemsetAsync(count, 0, sizeof(int), stream));
  if (n <= 0 || fmt == ColorFormat::rgba8) return;
  if (tiles) return count_nonfinite_tiles(Exec{stream}, fmt, color, width, n / width, tiles, count);
  if (fmt == ColorFormat::rgba32f)
    nonfinite_kernel<std::uint32_t, 0x7f800000u>
        <<<grid_for(n), kThreads, 0, stream>>>(static_cast<const std::uint32_t*>(color), n, count);
  else
    nonfinite_kernel<std::uint16_t, 0x7c00>
        <<<grid_for(n), kThreads, 0, stream>>>(static_cast<const std::uint16_t*>(color), n, count);
  check_launch("non-finite check kernel launch");
}

void cuda_find_tiles(ColorFormat fmt, Mode mode, const void* color, const float* depth,
                     std::int64_t width, std::int64_t height, std::uint8_t* tiles, void* copy_color,
                     float* copy_depth, cudaStream_t stream) {
  find_tiles(Exec{stream}, fmt, mode, color, depth, width, height, tiles, copy_color, copy_depth);
}

void cuda_clear_empty_tiles(ColorFormat fmt, void* color, float* depth, std::int64_t width,
                            std::int64_t height, const std::uint8_t* tiles, cudaStream_t stream) {
  const TileGeom g = TileGeom::of(width, height);
  if (g.count <= 0) return;
  clear_empty_tiles_kernel<<<grid_for_tiles(g.count), kThreads, 0, stream>>>(
      g, color, color ? bytes_per_pixel(fmt) : 0, depth, tiles);
  check_launch("empty tile kernel launch");
}

namespace cuda_emulation {

void find_tiles(ColorFormat fmt, Mode mode, const void* color, const float* depth,
                std::int64_t width, std::int64_t height, std::uint8_t* tiles, void* copy_color,
                float* copy_depth) {
  numacomp::find_tiles(on_host, fmt, mode, color, depth, width, height, tiles, copy_color,
                       copy_depth);
}

void clear_empty_tiles(ColorFormat fmt, void* color, float* depth, std::int64_t width,
                       std::int64_t height, const std::uint8_t* tiles) {
  const TileGeom g = TileGeom::of(width, height);
  const std::size_t bpp = color ? bytes_per_pixel(fmt) : 0;
  emulate_tiles(g.count, [&](unsigned b, unsigned gr, unsigned th) {
    clear_empty_tiles_body(g, color, bpp, depth, tiles, b, gr, th);
  });
}

int count_nonfinite(ColorFormat fmt, const void* color, std::int64_t width, std::int64_t height,
                    const std::uint8_t* tiles) {
  int count = 0;
  numacomp::count_nonfinite_tiles(on_host, fmt, color, width, height, tiles, &count);
  return count;
}

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n) {
  blend_pair(on_host, fmt, false, front, nullptr, back, nullptr, out, nullptr, n);
}

void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n) {
  blend_pair(on_host, fmt, true, cf, zf, cb, zb, cout, zout, n);
}

void blend_sources(ColorFormat fmt, Mode mode, const BlendSource* front, int nfront,
                   const BlendSource* back, int nback, void* acc_color, float* acc_depth,
                   std::int64_t n, const TileSpan* tiles) {
  numacomp::blend_sources(on_host, fmt, mode, front, nfront, back, nback, acc_color, acc_depth, n,
                          tiles);
}

void copy_tiles(const void* src_color, const float* src_depth, std::size_t bpp,
                const std::uint8_t* tiles, std::int64_t offset, std::int64_t width, void* dst_color,
                float* dst_depth, std::int64_t n) {
  numacomp::copy_tiles(on_host, src_color, src_depth, bpp, tiles, offset, width, dst_color,
                       dst_depth, n);
}

void plan_pass(ColorFormat fmt, Mode mode, const PlanProgram& program, const BlendSource* sources,
               void* out_color, float* out_depth, std::int64_t n, const std::uint8_t* const* tiles,
               std::int64_t width) {
  numacomp::plan_pass(on_host, fmt, mode, program, sources, out_color, out_depth, n, tiles, width);
}

void convert_color(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n) {
  numacomp::convert_color(on_host, from, src, to, dst, n);
}

void copy_depth(const float* src, float* dst, std::int64_t n, void* clear_color, ColorFormat fmt) {
  if (n <= 0) return;
  const std::size_t bpp = bytes_per_pixel(fmt);
  emulate(n, [&](unsigned b, unsigned g, unsigned th) {
    copy_depth_body(src, dst, clear_color, bpp, n, b, g, th);
  });
}

void clear_negative_zeros(ColorFormat fmt, void* color, std::int64_t n) {
  if (n <= 0 || fmt == ColorFormat::rgba8) return;
  const bool half = fmt == ColorFormat::rgba16f;
  emulate(n, [&](unsigned b, unsigned g, unsigned th) {
    clear_negative_zeros_body(color, half, n, b, g, th);
  });
}

}  // namespace cuda_emulation

}  // namespace numacomp
