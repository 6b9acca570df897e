// The CUDA kernels against the CPU operators of runtime/operators.hpp, in one process: every
// format, both modes, bit for bit. rgba8 over is checked exhaustively over every (front colour,
// front alpha, back value) triple; the float formats on random bit patterns (finite values of every
// magnitude, denormals, signed zeros, out-of-range premultiplied colour) and on valid premultiplied
// pixels.
//
// Every test runs twice: on the GPU ("gpu", skipped with the reason when there is none) and in the
// host emulation of the same kernel bodies ("emulated", collectives/cuda/blend_emulation.hpp), so
// CI without a GPU still checks the kernels' logic. When every test that was selected skipped, the
// program exits with 77, which CTest reports as skipped (SKIP_RETURN_CODE in tests/cuda.cmake).
#include <cuda_runtime_api.h>
#include <gtest/gtest.h>

#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <tuple>
#include <vector>

#include "collectives/cuda/blend_emulation.hpp"
#include "collectives/cuda/blend_kernels.hpp"
#include "collectives/cuda/device.hpp"
#include "collectives/sparse.hpp"
#include "cuda_test_main.hpp"
#include "runtime/error.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

#define SKIP_WITHOUT_GPU() \
  if (!cuda_usable()) GTEST_SKIP() << "no usable GPU: " << cuda_unusable_reason()

void ok(cudaError_t e) {
  ASSERT_EQ(e, cudaSuccess) << cudaGetErrorString(e);
}

// Memory of one backend: device memory for the GPU, host memory for the emulation.
class Buf {
 public:
  Buf(bool gpu, std::size_t bytes) : gpu_(gpu) {
    if (!gpu) {
      host_.resize(bytes ? bytes : 1);
      p_ = host_.data();
    } else if (cudaMalloc(&p_, bytes ? bytes : 1) != cudaSuccess) {
      throw std::runtime_error("cudaMalloc");
    }
  }
  template <class T>
  Buf(bool gpu, const std::vector<T>& v) : Buf(gpu, v.size() * sizeof(T)) {
    put(v);
  }
  ~Buf() {
    if (gpu_) cudaFree(p_);
  }
  Buf(const Buf&) = delete;
  template <class T>
  void put(const std::vector<T>& v) {
    if (!gpu_)
      std::memcpy(p_, v.data(), v.size() * sizeof(T));
    else if (cudaMemcpy(p_, v.data(), v.size() * sizeof(T), cudaMemcpyHostToDevice) != cudaSuccess)
      throw std::runtime_error("cudaMemcpy");
  }
  template <class T>
  std::vector<T> get(std::size_t count) const {
    std::vector<T> v(count);
    if (!gpu_)
      std::memcpy(v.data(), p_, count * sizeof(T));
    else if (cudaDeviceSynchronize() != cudaSuccess ||
             cudaMemcpy(v.data(), p_, count * sizeof(T), cudaMemcpyDeviceToHost) != cudaSuccess)
      throw std::runtime_error("cudaMemcpy");
    return v;
  }
  std::byte* bytes() const { return static_cast<std::byte*>(p_); }
  float* floats() const { return static_cast<float*>(p_); }

 private:
  bool gpu_;
  void* p_ = nullptr;
  std::vector<std::byte> host_;
};

// The launchers of one backend.
struct Kernels {
  bool gpu;
  void blend_over(ColorFormat f, const void* a, const void* b, void* o, std::int64_t n) const {
    gpu ? cuda_blend_over(f, a, b, o, n, nullptr) : cuda_emulation::blend_over(f, a, b, o, n);
  }
  void blend_z(ColorFormat f, const void* cf, const float* zf, const void* cb, const float* zb,
               void* co, float* zo, std::int64_t n) const {
    gpu ? cuda_blend_z(f, cf, zf, cb, zb, co, zo, n, nullptr)
        : cuda_emulation::blend_z(f, cf, zf, cb, zb, co, zo, n);
  }
  void blend_sources(ColorFormat f, Mode m, const BlendSource* fr, int nf, const BlendSource* bk,
                     int nb, void* ac, float* az, std::int64_t n,
                     const TileSpan* tiles = nullptr) const {
    gpu ? cuda_blend_sources(f, m, fr, nf, bk, nb, ac, az, n, nullptr, tiles)
        : cuda_emulation::blend_sources(f, m, fr, nf, bk, nb, ac, az, n, tiles);
  }
  void copy_tiles(const void* sc, const float* sz, std::size_t bpp, const std::uint8_t* tiles,
                  std::int64_t offset, std::int64_t width, void* dc, float* dz,
                  std::int64_t n) const {
    gpu ? cuda_copy_tiles(sc, sz, bpp, tiles, offset, width, dc, dz, n, nullptr)
        : cuda_emulation::copy_tiles(sc, sz, bpp, tiles, offset, width, dc, dz, n);
  }
  void convert(ColorFormat from, const void* s, ColorFormat to, void* d, std::int64_t n) const {
    gpu ? cuda_convert_color(from, s, to, d, n, nullptr)
        : cuda_emulation::convert_color(from, s, to, d, n);
  }
  void copy_depth(const float* s, float* d, std::int64_t n) const {
    gpu ? cuda_copy_depth(s, d, n, nullptr) : cuda_emulation::copy_depth(s, d, n);
  }
  void copy_depth_clearing(const float* s, float* d, void* c, ColorFormat f, std::int64_t n) const {
    gpu ? cuda_copy_depth(s, d, n, nullptr, c, f) : cuda_emulation::copy_depth(s, d, n, c, f);
  }
  void clear_negative_zeros(ColorFormat f, void* c, std::int64_t n) const {
    gpu ? cuda_clear_negative_zeros(f, c, n, nullptr)
        : cuda_emulation::clear_negative_zeros(f, c, n);
  }
};

bool is_nan_bits(ColorFormat f, const std::byte* p) {
  if (f == ColorFormat::rgba32f) {
    float v;
    std::memcpy(&v, p, 4);
    return std::isnan(v);
  }
  if (f == ColorFormat::rgba16f) {
    std::uint16_t h;
    std::memcpy(&h, p, 2);
    return (h & 0x7c00) == 0x7c00 && (h & 0x3ff) != 0;
  }
  return false;
}

// Channel-wise equality of two colour arrays: identical bits, or both NaN (NaN payloads of
// arithmetic are platform-defined; see blend_kernels.hpp). Returns the number of differing
// pixels and describes the first.
std::int64_t count_diffs(ColorFormat f, const std::vector<std::byte>& got,
                         const std::vector<std::byte>& want, std::int64_t n, std::string* first) {
  const std::size_t bpp = bytes_per_pixel(f), cb = bpp / 4;
  std::int64_t bad = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    bool same = true;
    for (int c = 0; c < 4; ++c) {
      const std::byte* g = got.data() + static_cast<std::size_t>(i) * bpp + c * cb;
      const std::byte* w = want.data() + static_cast<std::size_t>(i) * bpp + c * cb;
      if (std::memcmp(g, w, cb) != 0 && !(is_nan_bits(f, g) && is_nan_bits(f, w))) same = false;
    }
    if (!same && bad++ == 0 && first) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "pixel %lld: ", static_cast<long long>(i));
      *first = buf;
      for (std::size_t b = 0; b < bpp; ++b) {
        std::snprintf(buf, sizeof buf, "%02x", static_cast<unsigned>(got[i * bpp + b]));
        *first += buf;
      }
      *first += " (gpu) vs ";
      for (std::size_t b = 0; b < bpp; ++b) {
        std::snprintf(buf, sizeof buf, "%02x", static_cast<unsigned>(want[i * bpp + b]));
        *first += buf;
      }
      *first += " (cpu)";
    }
  }
  return bad;
}

// Random colour bytes of n pixels. `valid`: premultiplied pixels with channels in [0,1] (as the
// renderers produce). Otherwise arbitrary finite bit patterns: every exponent, denormals, signed
// zeros, colour larger than alpha, values far outside [0,1].
std::vector<std::byte> random_colors(ColorFormat f, std::int64_t n, std::uint64_t seed,
                                     bool valid) {
  test::Rng rng(seed);
  const std::size_t bpp = bytes_per_pixel(f);
  std::vector<std::byte> out(static_cast<std::size_t>(n) * bpp);
  for (std::int64_t i = 0; i < n; ++i) {
    std::byte* p = out.data() + static_cast<std::size_t>(i) * bpp;
    if (valid) {
      const double a = rng.uniform();
      const double c[4] = {a * rng.uniform(), a * rng.uniform(), a * rng.uniform(), a};
      // Special alphas often: 0 (empty) and 1 (opaque).
      const int kind = rng.below(8);
      double cc[4] = {c[0], c[1], c[2], c[3]};
      if (kind == 0) cc[0] = cc[1] = cc[2] = cc[3] = 0;
      if (kind == 1) cc[3] = 1;
      for (int ch = 0; ch < 4; ++ch) {
        if (f == ColorFormat::rgba8) {
          reinterpret_cast<std::uint8_t*>(p)[ch] =
              static_cast<std::uint8_t>(std::lround(cc[ch] * 255.0));
        } else if (f == ColorFormat::rgba16f) {
          const std::uint16_t h = Imath::half(static_cast<float>(cc[ch])).bits();
          std::memcpy(p + 2 * ch, &h, 2);
        } else {
          const float v = static_cast<float>(cc[ch]);
          std::memcpy(p + 4 * ch, &v, 4);
        }
      }
    } else {
      for (int ch = 0; ch < 4; ++ch) {
        if (f == ColorFormat::rgba8) {
          reinterpret_cast<std::uint8_t*>(p)[ch] = rng.byte();
        } else if (f == ColorFormat::rgba16f) {
          std::uint16_t h;
          do h = static_cast<std::uint16_t>(rng.next() >> 48);
          while ((h & 0x7c00) == 0x7c00);  // finite
          std::memcpy(p + 2 * ch, &h, 2);
        } else {
          std::uint32_t u;
          do u = static_cast<std::uint32_t>(rng.next() >> 32);
          while ((u & 0x7f800000u) == 0x7f800000u);
          // Half of the values near [0,1], where blending happens in practice.
          if (rng.below(2))
            u = (u & 0x807fffffu) | ((118u + static_cast<unsigned>(rng.below(10))) << 23);
          std::memcpy(p + 4 * ch, &u, 4);
        }
      }
    }
  }
  return out;
}

// Depths with many exact ties, signed zeros, infinities and neighbouring values.
std::vector<float> random_depths(std::int64_t n, std::uint64_t seed) {
  test::Rng rng(seed);
  const float pool[] = {0.0f, -0.0f,       0.25f,  std::nextafter(0.25f, 1.0f),
                        0.5f, kEmptyDepth, 1e-40f, -1.0f};
  std::vector<float> z(static_cast<std::size_t>(n));
  for (auto& v : z) v = rng.below(2) ? pool[rng.below(8)] : static_cast<float>(rng.uniform());
  return z;
}

using test::kFormats;

TEST(CudaKernels, ProbeReportsUsable) {
  SKIP_WITHOUT_GPU();
  EXPECT_TRUE(cuda_unusable_reason().empty());
  float* p = nullptr;
  ok(cudaMalloc(reinterpret_cast<void**>(&p), 16));
  EXPECT_EQ(memory_space(p), MemorySpace::device);
  float h = 0;
  EXPECT_EQ(memory_space(&h), MemorySpace::host);
  cudaFree(p);
}

// The backend of a test: true = the GPU, false = the host emulation of the kernels.
class OnBackend : public testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    if (GetParam() && !cuda_usable()) GTEST_SKIP() << "no usable GPU: " << cuda_unusable_reason();
  }
  bool gpu() const { return GetParam(); }
  Kernels k() const { return Kernels{GetParam()}; }
};

std::string backend_name(bool gpu) {
  return gpu ? "gpu" : "emulated";
}

// Every (front colour, front alpha, back value) triple of rgba8 over: 2^24 pixels, one launch.
TEST_P(OnBackend, Rgba8OverExhaustive) {
  const std::int64_t n = 1 << 24;
  std::vector<Rgba8> f(n), b(n), want(n);
  for (std::int64_t i = 0; i < n; ++i) {
    const auto fa = static_cast<std::uint8_t>(i >> 16), fc = static_cast<std::uint8_t>(i >> 8),
               bv = static_cast<std::uint8_t>(i);
    // r, g, b exercise the colour value against every alpha (including colour > alpha, which
    // saturates); the alpha channel blends alpha over alpha.
    f[i] = {fc, static_cast<std::uint8_t>(255 - fc), static_cast<std::uint8_t>(fc ^ 0x5a), fa};
    b[i] = {bv, static_cast<std::uint8_t>(255 - bv), static_cast<std::uint8_t>(bv ^ 0xa5),
            static_cast<std::uint8_t>(bv * 7)};
    want[i] = over(f[i], b[i]);
  }
  Buf df(gpu(), f), db(gpu(), b), dout(gpu(), n * sizeof(Rgba8));
  k().blend_over(ColorFormat::rgba8, df.bytes(), db.bytes(), dout.bytes(), n);
  const std::vector<Rgba8> got = dout.get<Rgba8>(n);
  std::int64_t bad = 0, first = -1;
  for (std::int64_t i = 0; i < n; ++i)
    if (std::memcmp(&got[i], &want[i], 4) != 0 && bad++ == 0) first = i;
  EXPECT_EQ(bad, 0) << "first mismatch at front alpha " << (first >> 16) << ", front colour "
                    << ((first >> 8) & 255) << ", back " << (first & 255);
}

class PerFormat : public testing::TestWithParam<std::tuple<bool, ColorFormat>> {
 protected:
  void SetUp() override {
    if (gpu() && !cuda_usable()) GTEST_SKIP() << "no usable GPU: " << cuda_unusable_reason();
  }
  bool gpu() const { return std::get<0>(GetParam()); }
  ColorFormat fmt() const { return std::get<1>(GetParam()); }
  Kernels k() const { return Kernels{gpu()}; }
};

TEST_P(PerFormat, OverMatchesCpu) {
  const ColorFormat f = fmt();
  const std::int64_t n = 200003;  // not a multiple of the tile
  for (const bool valid : {true, false}) {
    const auto fr = random_colors(f, n, 11 + valid, valid),
               bk = random_colors(f, n, 23 + valid, valid);
    std::vector<std::byte> want(fr.size());
    blend_over(f, fr.data(), bk.data(), want.data(), n);
    Buf df(gpu(), fr), db(gpu(), bk), dout(gpu(), fr.size());
    k().blend_over(f, df.bytes(), db.bytes(), dout.bytes(), n);
    std::string first;
    EXPECT_EQ(count_diffs(f, dout.get<std::byte>(fr.size()), want, n, &first), 0)
        << to_string(f) << (valid ? " valid pixels: " : " random bits: ") << first;
    // In place (out aliases the back input), as the engine uses it.
    k().blend_over(f, df.bytes(), db.bytes(), db.bytes(), n);
    EXPECT_EQ(count_diffs(f, db.get<std::byte>(fr.size()), want, n, &first), 0)
        << "in place: " << first;
  }
}

TEST_P(PerFormat, DepthTestMatchesCpu) {
  const ColorFormat f = fmt();
  const std::int64_t n = 150001;
  const auto cf = random_colors(f, n, 5, false), cb = random_colors(f, n, 6, false);
  const auto zf = random_depths(n, 7), zb = random_depths(n, 8);
  std::vector<std::byte> want(cf.size());
  std::vector<float> wz(static_cast<std::size_t>(n));
  blend_z(f, cf.data(), zf.data(), cb.data(), zb.data(), want.data(), wz.data(), n);
  Buf dcf(gpu(), cf), dcb(gpu(), cb), dzf(gpu(), zf), dzb(gpu(), zb), dco(gpu(), cf.size()),
      dzo(gpu(), zf.size() * 4);
  k().blend_z(f, dcf.bytes(), dzf.floats(), dcb.bytes(), dzb.floats(), dco.bytes(), dzo.floats(),
              n);
  std::string first;
  EXPECT_EQ(count_diffs(f, dco.get<std::byte>(cf.size()), want, n, &first), 0) << first;
  const auto gz = dzo.get<float>(zf.size());
  EXPECT_EQ(std::memcmp(gz.data(), wz.data(), wz.size() * 4), 0);
}

// The fused round kernel equals the CPU engine's sequence of pairwise blends: front members
// nearest first (each in front of the accumulator), then back members nearest first. 20 sources
// exceed one launch's table, so the chunked path is covered too. Depth mode: depth alone, and the
// colour is left as it was.
TEST_P(PerFormat, FusedSourcesMatchPairwiseSequence) {
  const ColorFormat f = fmt();
  const std::size_t bpp = bytes_per_pixel(f);
  const std::int64_t n = 40961;
  for (const Mode mode : {Mode::z, Mode::over, Mode::depth}) {
    const bool has_depth = mode != Mode::over;
    for (const auto& [nf, nb] :
         {std::pair{0, 1}, {1, 0}, {1, 1}, {3, 4}, {7, 0}, {0, 9}, {9, 11}}) {
      const std::uint64_t seed = 1000 * nf + 10 * nb + static_cast<std::uint64_t>(mode);
      auto acc = random_colors(f, n, seed, true);
      auto accz = random_depths(n, seed + 1);
      std::vector<std::vector<std::byte>> srcs;
      std::vector<std::vector<float>> srcz;
      for (int j = 0; j < nf + nb; ++j) {
        srcs.push_back(random_colors(f, n, seed + 10 + j, true));
        srcz.push_back(random_depths(n, seed + 50 + j));
      }
      Buf dacc(gpu(), acc), daccz(gpu(), accz);
      std::vector<std::unique_ptr<Buf>> dc, dz;
      std::vector<BlendSource> front, back;
      for (int j = 0; j < nf + nb; ++j) {
        dc.push_back(std::make_unique<Buf>(gpu(), srcs[j]));
        dz.push_back(std::make_unique<Buf>(gpu(), srcz[j]));
        // Depth mode reads no colour: its sources have none.
        const BlendSource s{mode == Mode::depth ? nullptr : dc.back()->bytes(),
                            has_depth ? dz.back()->floats() : nullptr};
        (j < nf ? front : back).push_back(s);
      }
      k().blend_sources(f, mode, front.data(), nf, back.data(), nb, dacc.bytes(),
                        has_depth ? daccz.floats() : nullptr, n);
      for (int j = 0; j < nf + nb; ++j) {
        const bool is_front = j < nf;
        if (mode == Mode::z) {
          if (is_front)
            blend_z(f, srcs[j].data(), srcz[j].data(), acc.data(), accz.data(), acc.data(),
                    accz.data(), n);
          else
            blend_z(f, acc.data(), accz.data(), srcs[j].data(), srcz[j].data(), acc.data(),
                    accz.data(), n);
        } else if (mode == Mode::depth) {
          if (is_front)
            blend_depth(srcz[j].data(), accz.data(), accz.data(), n);
          else
            blend_depth(accz.data(), srcz[j].data(), accz.data(), n);
        } else if (is_front) {
          blend_over(f, srcs[j].data(), acc.data(), acc.data(), n);
        } else {
          blend_over(f, acc.data(), srcs[j].data(), acc.data(), n);
        }
      }
      std::string first;
      EXPECT_EQ(count_diffs(f, dacc.get<std::byte>(acc.size()), acc, n, &first), 0)
          << to_string(f) << " " << to_string(mode) << " front " << nf << " back " << nb << ": "
          << first;
      if (has_depth) {
        const auto gz = daccz.get<float>(accz.size());
        EXPECT_EQ(std::memcmp(gz.data(), accz.data(), accz.size() * 4), 0);
      }
      (void)bpp;
    }
  }
}

// Pixel i of a width-wide image lies in tile (i / width / kSide) * across(width) + i % width /
// kSide (TileMask order).
std::int64_t tile_of_pixel(std::int64_t i, std::int64_t width) {
  return (i / width / TileMask::kSide) * TileMask::across(width) + i % width / TileMask::kSide;
}

// Pixels as the load leaves them (no -0 colour channel; in z mode no colour where depth is
// +infinity), with the tiles flagged 0 in `flags` (when given) made empty: colour 0, depth
// +infinity.
void canonical_with_tiles(ColorFormat f, Mode mode, std::vector<std::byte>& c,
                          std::vector<float>& z, const std::vector<std::uint8_t>* flags,
                          std::int64_t width) {
  const std::size_t bpp = bytes_per_pixel(f);
  const std::int64_t n = static_cast<std::int64_t>(z.size());
  for (std::int64_t i = 0; i < n; ++i) {
    std::byte* p = c.data() + static_cast<std::size_t>(i) * bpp;
    if (f == ColorFormat::rgba32f)
      for (int ch = 0; ch < 4; ++ch) {
        std::uint32_t u;
        std::memcpy(&u, p + 4 * ch, 4);
        if (u == 0x80000000u) std::memset(p + 4 * ch, 0, 4);
      }
    if (f == ColorFormat::rgba16f)
      for (int ch = 0; ch < 4; ++ch) {
        std::uint16_t h;
        std::memcpy(&h, p + 2 * ch, 2);
        if (h == 0x8000u) std::memset(p + 2 * ch, 0, 2);
      }
    const bool empty = flags && (*flags)[static_cast<std::size_t>(tile_of_pixel(i, width))] == 0;
    if (empty) z[static_cast<std::size_t>(i)] = kEmptyDepth;
    if (empty || (mode == Mode::z && z[static_cast<std::size_t>(i)] == kEmptyDepth))
      std::memset(p, 0, bpp);
  }
}

// A blend given tiles (TileSpan) writes what the blend without them writes, when the tiles flagged
// 0 hold empty pixels, and raises exactly the accumulator's flags of the tiles in its range where
// some source may hold a fragment: sources with and without tiles, more sources than one launch
// takes, a range starting and ending inside tiles of an odd-sized image.
TEST_P(PerFormat, TiledSourcesEqualTheBlendWithoutTiles) {
  const ColorFormat f = fmt();
  const std::int64_t width = 77, height = 45, pixels = width * height;
  const std::int64_t ntiles = TileMask::count_for(width, height);
  for (const Mode mode : {Mode::z, Mode::over, Mode::depth}) {
    const bool has_depth = mode != Mode::over;
    for (const auto& [nf, nb] : {std::pair{1, 0}, {0, 1}, {2, 3}, {9, 11}}) {
      const std::uint64_t seed = 7000 + 100 * nf + nb + 10 * static_cast<std::uint64_t>(mode);
      test::Rng rng(seed);
      const std::int64_t offset = 123 + rng.below(40), n = pixels - offset - 50;
      auto random_flags = [&] {
        std::vector<std::uint8_t> t(static_cast<std::size_t>(ntiles));
        for (auto& v : t) v = static_cast<std::uint8_t>(rng.below(2));
        return t;
      };
      // The accumulator: the whole image, blended over range [offset, offset + n).
      std::vector<std::uint8_t> acc_flags = random_flags();
      auto acc = random_colors(f, pixels, seed + 1, true);
      auto accz = random_depths(pixels, seed + 2);
      canonical_with_tiles(f, mode, acc, accz, &acc_flags, width);
      const int count = nf + nb;
      std::vector<std::vector<std::byte>> srcs(static_cast<std::size_t>(count));
      std::vector<std::vector<float>> srcz(static_cast<std::size_t>(count));
      std::vector<std::vector<std::uint8_t>> flags(static_cast<std::size_t>(count));
      std::vector<bool> has_tiles(static_cast<std::size_t>(count));
      std::vector<std::uint8_t> want_flags = acc_flags;
      for (int j = 0; j < count; ++j) {
        const auto sj = static_cast<std::size_t>(j);
        has_tiles[sj] = j % 4 != 3;  // every fourth source has no tiles: all may be active
        flags[sj] = random_flags();
        srcs[sj] = random_colors(f, pixels, seed + 10 + j, true);
        srcz[sj] = random_depths(pixels, seed + 50 + j);
        canonical_with_tiles(f, mode, srcs[sj], srcz[sj], has_tiles[sj] ? &flags[sj] : nullptr,
                             width);
        for (std::int64_t i = offset; i < offset + n; ++i) {
          const std::int64_t t = tile_of_pixel(i, width);
          if (!has_tiles[sj] || flags[sj][static_cast<std::size_t>(t)])
            want_flags[static_cast<std::size_t>(t)] = 1;
        }
      }
      auto blend = [&](bool tiled) {
        Buf dacc(gpu(), acc), daccz(gpu(), accz), dflags(gpu(), acc_flags);
        std::vector<std::unique_ptr<Buf>> dc, dz, dt;
        std::vector<BlendSource> front, back;
        const std::size_t bpp = bytes_per_pixel(f), off = static_cast<std::size_t>(offset);
        for (int j = 0; j < count; ++j) {
          const auto sj = static_cast<std::size_t>(j);
          dc.push_back(std::make_unique<Buf>(gpu(), srcs[sj]));
          dz.push_back(std::make_unique<Buf>(gpu(), srcz[sj]));
          dt.push_back(std::make_unique<Buf>(gpu(), flags[sj]));
          const BlendSource s{mode == Mode::depth ? nullptr : dc.back()->bytes() + off * bpp,
                              has_depth ? dz.back()->floats() + offset : nullptr,
                              tiled && has_tiles[sj]
                                  ? reinterpret_cast<const std::uint8_t*>(dt.back()->bytes())
                                  : nullptr};
          (j < nf ? front : back).push_back(s);
        }
        const TileSpan span{reinterpret_cast<std::uint8_t*>(dflags.bytes()), offset, width};
        k().blend_sources(f, mode, front.data(), nf, back.data(), nb,
                          mode == Mode::depth ? nullptr : dacc.bytes() + off * bpp,
                          has_depth ? daccz.floats() + offset : nullptr, n,
                          tiled ? &span : nullptr);
        return std::tuple{dacc.get<std::byte>(acc.size()), daccz.get<float>(accz.size()),
                          dflags.get<std::uint8_t>(acc_flags.size())};
      };
      const auto [want_c, want_z, unused] = blend(false);
      const auto [got_c, got_z, got_flags] = blend(true);
      (void)unused;
      const std::string what = std::string(to_string(f)) + " " + std::string(to_string(mode)) +
                               " front " + std::to_string(nf) + " back " + std::to_string(nb);
      std::string first;
      if (mode != Mode::depth) {
        EXPECT_EQ(count_diffs(f, got_c, want_c, pixels, &first), 0) << what << ": " << first;
      }
      if (has_depth) {
        EXPECT_EQ(std::memcmp(got_z.data(), want_z.data(), want_z.size() * 4), 0) << what;
      }
      EXPECT_EQ(got_flags, want_flags) << what;
    }
  }
}

// A tile copy writes the source's pixels, and empty ones (colour 0, depth +infinity) for those of
// tiles flagged 0, over exactly its range, with or without depth.
TEST_P(PerFormat, TileCopyWritesEmptyTilesAndTheRest) {
  const ColorFormat f = fmt();
  const std::size_t bpp = bytes_per_pixel(f);
  const std::int64_t width = 70, height = 37, pixels = width * height, offset = 101,
                     n = pixels - offset - 33;
  test::Rng rng(91);
  std::vector<std::uint8_t> flags(static_cast<std::size_t>(TileMask::count_for(width, height)));
  for (auto& v : flags) v = static_cast<std::uint8_t>(rng.below(2));
  const auto c = random_colors(f, pixels, 92, true);
  const auto z = random_depths(pixels, 93);
  for (const bool with_depth : {true, false}) {
    const std::vector<std::byte> poison(c.size(), std::byte{0xa5});
    const std::vector<float> zpoison(z.size(), -2.0f);
    Buf sc(gpu(), c), sz(gpu(), z), tf(gpu(), flags), dc(gpu(), poison), dz(gpu(), zpoison);
    k().copy_tiles(sc.bytes() + static_cast<std::size_t>(offset) * bpp, sz.floats() + offset, bpp,
                   reinterpret_cast<const std::uint8_t*>(tf.bytes()), offset, width,
                   dc.bytes() + static_cast<std::size_t>(offset) * bpp,
                   with_depth ? dz.floats() + offset : nullptr, n);
    const auto gc = dc.get<std::byte>(c.size());
    const auto gz = dz.get<float>(z.size());
    std::int64_t bad = 0;
    for (std::int64_t i = 0; i < pixels; ++i) {
      const auto si = static_cast<std::size_t>(i);
      const bool in = i >= offset && i < offset + n;
      const bool empty = flags[static_cast<std::size_t>(tile_of_pixel(i, width))] == 0;
      std::vector<std::byte> want_c(c.begin() + static_cast<std::ptrdiff_t>(si * bpp),
                                    c.begin() + static_cast<std::ptrdiff_t>((si + 1) * bpp));
      if (!in) std::fill(want_c.begin(), want_c.end(), std::byte{0xa5});
      if (in && empty) std::fill(want_c.begin(), want_c.end(), std::byte{0});
      const float want_z = !in || !with_depth ? -2.0f : empty ? kEmptyDepth : z[si];
      if (std::memcmp(gc.data() + si * bpp, want_c.data(), bpp) != 0 ||
          std::memcmp(&gz[si], &want_z, 4) != 0)
        ++bad;
    }
    EXPECT_EQ(bad, 0) << to_string(f) << (with_depth ? " with depth" : " colour only");
  }
}

// Pointers with only the alignment C++ guarantees for the pixel type take the element-wise path
// and give the same result.
TEST_P(PerFormat, UnalignedPointers) {
  const ColorFormat f = fmt();
  const std::size_t bpp = bytes_per_pixel(f);
  const std::size_t shift = f == ColorFormat::rgba8 ? 1 : f == ColorFormat::rgba16f ? 2 : 4;
  const std::int64_t n = 9999;
  const auto fr = random_colors(f, n, 91, true), bk = random_colors(f, n, 92, true);
  std::vector<std::byte> want(fr.size());
  blend_over(f, fr.data(), bk.data(), want.data(), n);
  std::vector<std::byte> fs(fr.size() + shift), bs(bk.size() + shift);
  std::memcpy(fs.data() + shift, fr.data(), fr.size());
  std::memcpy(bs.data() + shift, bk.data(), bk.size());
  Buf df(gpu(), fs), db(gpu(), bs), dout(gpu(), fr.size() + shift);
  k().blend_over(f, df.bytes() + shift, db.bytes() + shift, dout.bytes() + shift, n);
  auto got = dout.get<std::byte>(fr.size() + shift);
  got.erase(got.begin(), got.begin() + static_cast<std::ptrdiff_t>(shift));
  std::string first;
  EXPECT_EQ(count_diffs(f, got, want, n, &first), 0) << first;
  // The fused kernel too, in z mode (colour moved as raw words).
  const auto zf = random_depths(n, 93), zb = random_depths(n, 94);
  std::vector<std::byte> wc(bk.size());
  std::vector<float> wz = zb;
  blend_z(f, fr.data(), zf.data(), bk.data(), zb.data(), wc.data(), wz.data(), n);
  Buf dzf(gpu(), zf), dzb(gpu(), zb);
  db.put(bs);
  const BlendSource s{df.bytes() + shift, dzf.floats()};
  k().blend_sources(f, Mode::z, &s, 1, nullptr, 0, db.bytes() + shift, dzb.floats(), n);
  got = db.get<std::byte>(bk.size() + shift);
  got.erase(got.begin(), got.begin() + static_cast<std::ptrdiff_t>(shift));
  EXPECT_EQ(count_diffs(f, got, wc, n, &first), 0) << "fused, z mode: " << first;
  (void)bpp;
}

INSTANTIATE_TEST_SUITE_P(Kernels, PerFormat,
                         testing::Combine(testing::Bool(), testing::ValuesIn(kFormats)),
                         [](const testing::TestParamInfo<std::tuple<bool, ColorFormat>>& i) {
                           return backend_name(std::get<0>(i.param)) + "_" +
                                  std::string(to_string(std::get<1>(i.param)));
                         });

// cuda_convert_color against numacomp::convert for every pair of formats, on values inside and
// outside [0,1], NaN, infinities and denormals.
TEST_P(OnBackend, ConvertMatchesCpu) {
  const std::int64_t n = 65537;
  for (const ColorFormat from : kFormats) {
    auto bytes = random_colors(from, n, 300 + static_cast<int>(from), false);
    if (from != ColorFormat::rgba8) {
      // Add the special values the random finite patterns do not have.
      const float specials[] = {std::nanf(""), -std::nanf(""), kEmptyDepth, -kEmptyDepth,
                                1.0f,          0.0f,           -0.0f,       1e-45f,
                                65504.0f,      65520.0f,       0.99999994f, 0.5f / 255};
      for (std::size_t s = 0; s < std::size(specials); ++s) {
        if (from == ColorFormat::rgba32f) {
          std::memcpy(bytes.data() + 4 * s, &specials[s], 4);
        } else {
          const std::uint16_t h = Imath::half(specials[s]).bits();
          std::memcpy(bytes.data() + 2 * s, &h, 2);
        }
      }
    }
    const ImageDesc sd{n, 1, from, false};
    Buf dsrc(gpu(), bytes);
    for (const ColorFormat to : kFormats) {
      Image want(ImageDesc{n, 1, to, false});
      convert(ConstImageView(sd, bytes.data(), nullptr), want.view());
      const std::size_t ob = want.desc().color_bytes();
      Buf dst(gpu(), ob);
      k().convert(from, dsrc.bytes(), to, dst.bytes(), n);
      std::vector<std::byte> w(want.view().color(), want.view().color() + ob);
      std::string first;
      EXPECT_EQ(count_diffs(to, dst.get<std::byte>(ob), w, n, &first), 0)
          << to_string(from) << " -> " << to_string(to) << ": " << first;
    }
  }
}

TEST_P(OnBackend, DepthCopy) {
  std::vector<float> z = random_depths(5000, 77);
  z[3] = std::nanf("");
  z[4] = -std::nanf("");
  Buf d(gpu(), z), o(gpu(), z.size() * 4);
  k().copy_depth(d.floats(), o.floats(), static_cast<std::int64_t>(z.size()));
  const auto got = o.get<float>(z.size());
  for (std::size_t i = 0; i < z.size(); ++i) {
    const float want = std::isnan(z[i]) ? kEmptyDepth : z[i];
    ASSERT_EQ(std::memcmp(&got[i], &want, 4), 0) << "pixel " << i;
  }
}

// The device load (colour in the working format as it is; in z mode depth through copy_depth,
// which clears the colour of pixels without a fragment; in over mode clear_negative_zeros) leaves
// the bytes the CPU load (load_pixels) leaves: in z mode the colour of a pixel without a fragment
// (depth NaN or +infinity) zero, in over mode no -0 channel.
TEST_P(OnBackend, LoadedPixelsAreTheHostLoads) {
  constexpr std::int64_t n = 3001;
  const float pool[] = {0.0f, -0.0f, 0.25f, 1.0f, 0.5f, -0.0f, 1e-3f, 0.75f};
  for (Mode mode : {Mode::z, Mode::over})
    for (ColorFormat f : kFormats) {
      SCOPED_TRACE(std::string(to_string(mode)) + " " + std::string(to_string(f)));
      test::Rng rng(static_cast<std::uint64_t>(91 + 7 * static_cast<int>(f)));
      Image src(ImageDesc{n, 1, f, mode == Mode::z});
      const std::size_t bpp = bytes_per_pixel(f);
      for (std::int64_t i = 0; i < n; ++i) {
        std::byte* px = src.view().color() + static_cast<std::size_t>(i) * bpp;
        // Every channel zero, signed zero or a value, whole pixels of signed zeros among them.
        const bool zeros = rng.below(4) == 0;
        for (int c = 0; c < 4; ++c) {
          const float v = zeros ? (rng.below(2) ? -0.0f : 0.0f) : pool[rng.below(8)];
          if (f == ColorFormat::rgba32f) {
            std::memcpy(px + 4 * c, &v, 4);
          } else if (f == ColorFormat::rgba16f) {
            const std::uint16_t h = Imath::half(v).bits();
            std::memcpy(px + 2 * c, &h, 2);
          } else {
            px[c] = static_cast<std::byte>(zeros ? 0 : rng.below(256));
          }
        }
      }
      std::vector<float> z;
      if (mode == Mode::z) {
        z = random_depths(n, 92);
        z[3] = std::nanf("");
        z[4] = -std::nanf("");
        std::copy(z.begin(), z.end(), src.view().depth());
      }
      // The CPU load.
      const WireFormat w = WireFormat::of(mode, f, f, true, DepthWire::f32);
      std::vector<std::byte> want_c(static_cast<std::size_t>(n) * bpp);
      std::vector<float> want_z(mode == Mode::z ? static_cast<std::size_t>(n) : 0);
      load_pixels(w, DepthCodec{}, false, src.view(), 0,
                  Planes{want_c.data(), mode == Mode::z ? want_z.data() : nullptr}, 0, n);
      // The device load's steps.
      const std::vector<std::byte> in_c(src.view().color(), src.view().color() + n * bpp);
      Buf c(gpu(), in_c), d(gpu(), std::max<std::size_t>(z.size(), 1) * 4);
      if (mode == Mode::z) {
        Buf zin(gpu(), z);
        k().copy_depth_clearing(zin.floats(), d.floats(), c.bytes(), f, n);
        const auto got_z = d.get<float>(z.size());
        ASSERT_EQ(std::memcmp(got_z.data(), want_z.data(), z.size() * 4), 0);
      } else {
        k().clear_negative_zeros(f, c.bytes(), n);
      }
      const auto got_c = c.get<std::byte>(want_c.size());
      for (std::int64_t i = 0; i < n; ++i)
        ASSERT_EQ(std::memcmp(got_c.data() + i * bpp, want_c.data() + i * bpp, bpp), 0)
            << "pixel " << i;
    }
}

TEST(CudaKernels, FillDepth) {
  SKIP_WITHOUT_GPU();
  std::vector<float> z = random_depths(5000, 78);
  Buf o(true, z);
  cuda_fill_depth(o.floats(), kEmptyDepth, 4999, nullptr);
  const auto filled = o.get<float>(z.size());
  for (std::size_t i = 0; i < 4999; ++i) ASSERT_EQ(filled[i], kEmptyDepth);
  EXPECT_EQ(std::memcmp(&filled[4999], &z[4999], 4), 0) << "wrote past n";
}

TEST(CudaKernels, DeviceImageRoundTrip) {
  SKIP_WITHOUT_GPU();
  const ImageDesc d{37, 11, ColorFormat::rgba16f, true};
  const Image src = test::make_image(d, test::ImageSpec{test::Content::sparse, 5}, 0);
  DeviceImage dev(d);
  Image back(d);
  dev.download(back.view());
  EXPECT_TRUE(test::same_bytes(back.view(), Image(d).view(), {0, d.pixels()})) << "new = empty";
  dev.upload(src);
  dev.download(back.view());
  EXPECT_TRUE(test::same_bytes(back.view(), src.view(), {0, d.pixels()}));
  EXPECT_THROW(dev.upload(Image(ImageDesc{36, 11, ColorFormat::rgba16f, true})), Error);
}

INSTANTIATE_TEST_SUITE_P(Kernels, OnBackend, testing::Bool(),
                         [](const testing::TestParamInfo<bool>& i) {
                           return backend_name(i.param);
                         });

}  // namespace
}  // namespace numacomp

int main(int argc, char** argv) {
  return numacomp::test::run_cuda_tests(argc, argv);
}
