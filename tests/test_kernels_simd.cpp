// The vectorised range kernels (runtime/kernels_simd.cpp) against the scalar ones, bit for bit
// (where over makes a NaN, any NaN: see same_blended_colour), on
// every instruction set Highway compiled and this CPU runs (each forced in turn): every format,
// lengths 0 to 1000 (all vector tails), unaligned starts, outputs aliasing inputs, colour with
// NaN, infinities, -0 and denormals, depth with ties (-0 against +0 included) and infinities.
#include <gtest/gtest.h>
#include <hwy/targets.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "runtime/half.hpp"
#include "runtime/image.hpp"
#include "runtime/kernels.hpp"
#include "runtime/operators.hpp"
#include "runtime/pixel_rules.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::Rng;

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr std::int64_t kMaxLen = 1000;
constexpr std::size_t kPad = 64;  // bytes before and after every range, checked untouched

// Runs f once per instruction set the dispatch can use here, with simd:: forced to it.
template <class F>
void for_each_target(F&& f) {
  hwy::SetSupportedTargetsForTest(0);
  const std::vector<std::int64_t> targets = hwy::SupportedAndGeneratedTargets();
  ASSERT_FALSE(targets.empty());
  for (const std::int64_t t : targets) {
    hwy::SetSupportedTargetsForTest(t);
    SCOPED_TRACE(std::string("target ") + hwy::TargetName(t));
    ASSERT_EQ(simd::target_name(), hwy::TargetName(t));
    f();
    if (::testing::Test::HasFatalFailure()) break;
  }
  hwy::SetSupportedTargetsForTest(0);
}

float special_float(Rng& rng) {
  static const float kSpecial[] = {0.0f,
                                   -0.0f,
                                   1.0f,
                                   0.5f,
                                   kInf,
                                   -kInf,
                                   std::numeric_limits<float>::quiet_NaN(),
                                   std::bit_cast<float>(0x7f800001u),  // signalling NaN
                                   std::bit_cast<float>(0xffc12345u),  // negative NaN, payload
                                   std::numeric_limits<float>::denorm_min(),
                                   -std::numeric_limits<float>::denorm_min(),
                                   1e-40f,
                                   std::numeric_limits<float>::max(),
                                   -1.0f,
                                   2.0f,
                                   std::nextafter(1.0f, 0.0f)};
  switch (rng.below(4)) {
    case 0:
      return kSpecial[rng.below(static_cast<int>(std::size(kSpecial)))];
    case 1:
      return std::bit_cast<float>(static_cast<std::uint32_t>(rng.next()));  // any bits
    default:
      return static_cast<float>(rng.uniform());
  }
}

std::uint16_t special_half(Rng& rng) {
  static const std::uint16_t kSpecial[] = {0x0000, 0x8000, 0x3c00, 0x3800, 0x7c00, 0xfc00,
                                           0x7e00, 0x7c01, 0xfe55, 0x0001, 0x83ff, 0x7bff};
  switch (rng.below(3)) {
    case 0:
      return kSpecial[rng.below(static_cast<int>(std::size(kSpecial)))];
    case 1:
      return static_cast<std::uint16_t>(rng.next());
    default:
      return float_to_half(static_cast<float>(rng.uniform()));
  }
}

// Random colour bytes for n pixels of fmt.
std::vector<std::uint8_t> random_colour(ColorFormat fmt, std::int64_t n, Rng& rng) {
  std::vector<std::uint8_t> c(static_cast<std::size_t>(n) * bytes_per_pixel(fmt));
  switch (fmt) {
    case ColorFormat::rgba8:
      for (std::size_t i = 0; i < c.size(); ++i) {
        c[i] = rng.byte();
        // Alpha 0 and 255 often: the identities and the skip paths live there.
        if (i % 4 == 3 && rng.below(4) == 0) c[i] = rng.below(2) ? 255 : 0;
      }
      break;
    case ColorFormat::rgba16f:
      for (std::size_t i = 0; i < c.size(); i += 2) {
        const std::uint16_t h = special_half(rng);
        std::memcpy(&c[i], &h, 2);
      }
      break;
    case ColorFormat::rgba32f:
      for (std::size_t i = 0; i < c.size(); i += 4) {
        const float v = special_float(rng);
        std::memcpy(&c[i], &v, 4);
      }
      break;
  }
  return c;
}

// NaN-free depth with many ties.
std::vector<float> random_depth(std::int64_t n, Rng& rng) {
  static const float kLevels[] = {0.0f, -0.0f, 0.25f, 0.5f, 1.0f, kInf, -kInf, 1e-40f};
  std::vector<float> z(static_cast<std::size_t>(n));
  for (auto& v : z)
    v = rng.below(2) ? kLevels[rng.below(static_cast<int>(std::size(kLevels)))]
                     : static_cast<float>(rng.uniform());
  return z;
}

// A byte arena with a guard band, so a kernel writing outside its range is caught.
struct Arena {
  std::vector<std::uint8_t> bytes;
  explicit Arena(std::size_t n) : bytes(n + 2 * kPad + 64, 0xa5) {}
  std::uint8_t* at(std::size_t offset) {  // offset from a 64-byte aligned origin after the pad
    auto p = reinterpret_cast<std::uintptr_t>(bytes.data()) + kPad;
    p = (p + 63) & ~std::uintptr_t{63};
    return reinterpret_cast<std::uint8_t*>(p) + offset;
  }
};

// Whether [offset, offset + len) and the guard bands either side are equal in both arenas.
bool same_window(Arena& a, Arena& b, std::size_t offset, std::size_t len) {
  return std::memcmp(a.at(offset) - kPad, b.at(offset) - kPad, len + 2 * kPad) == 0;
}

// same_window for colour that over blended: the guard bands equal, and inside them every channel
// equal, bit for bit, or NaN in both. IEEE 754 leaves the payload of an operation on two NaNs to
// the implementation, and compilers may swap a product's operands (x86 keeps the first operand's
// payload), so a NaN colour channel may carry another payload from another compilation of the
// same rule (the sanitizer build's scalar code does). Every other bit is the rule's.
bool same_blended_colour(ColorFormat fmt, Arena& a, Arena& b, std::size_t offset, std::size_t len) {
  if (std::memcmp(a.at(offset) - kPad, b.at(offset) - kPad, kPad) != 0 ||
      std::memcmp(a.at(offset) + len, b.at(offset) + len, kPad) != 0)
    return false;
  if (std::memcmp(a.at(offset), b.at(offset), len) == 0) return true;
  if (fmt == ColorFormat::rgba8) return false;
  const std::size_t size = fmt == ColorFormat::rgba16f ? 2 : 4;
  const std::uint32_t exponent = size == 2 ? 0x7c00u : 0x7f800000u;
  const std::uint32_t magnitude = size == 2 ? 0x7fffu : 0x7fffffffu;
  auto is_nan = [&](std::uint32_t v) { return (v & magnitude) > exponent; };
  for (std::size_t i = 0; i < len; i += size) {
    std::uint32_t x = 0, y = 0;
    std::memcpy(&x, a.at(offset) + i, size);
    std::memcpy(&y, b.at(offset) + i, size);
    if (x != y && !(is_nan(x) && is_nan(y))) return false;
  }
  return true;
}

enum class Alias { none, front, back, mixed };  // mixed: colour out = front, depth out = back
const Alias kAliases[] = {Alias::none, Alias::front, Alias::back, Alias::mixed};

// One blend case: the same inputs laid out the same way for scalar:: and simd::, then the arenas
// (outputs, aliased inputs and guard bands) compared byte for byte.
struct BlendCase {
  ColorFormat fmt;
  std::int64_t n;
  std::size_t coff;  // colour start, bytes past an aligned origin
  std::size_t zoff;  // depth start, floats past an aligned origin
  Alias alias;
};

struct BlendBuffers {
  Arena cf, cb, co, zf, zb, zo;
  explicit BlendBuffers(std::size_t cbytes, std::size_t zbytes)
      : cf(cbytes), cb(cbytes), co(cbytes), zf(zbytes), zb(zbytes), zo(zbytes) {}
};

template <class Run>
void run_blend(const BlendCase& c, const std::vector<std::uint8_t>& f,
               const std::vector<std::uint8_t>& b, const std::vector<float>& zf,
               const std::vector<float>& zb, BlendBuffers& buf, Run run) {
  const std::size_t cbytes = static_cast<std::size_t>(c.n) * bytes_per_pixel(c.fmt),
                    zbytes = static_cast<std::size_t>(c.n) * sizeof(float);
  // The guard bands and the outputs start from the arena's fill, not from an earlier case's
  // output (which may hold NaNs whose payloads legitimately differ between the two kernels); the
  // inputs are copied over their windows below.
  auto refill = [](Arena& a, std::size_t offset, std::size_t len, bool window) {
    std::memset(a.at(offset) - kPad, 0xa5, kPad);
    std::memset(a.at(offset) + len, 0xa5, kPad);
    if (window && len) std::memset(a.at(offset), 0xa5, len);
  };
  refill(buf.cf, c.coff, cbytes, false);
  refill(buf.cb, c.coff, cbytes, false);
  refill(buf.co, c.coff, cbytes, true);
  refill(buf.zf, c.zoff * 4, zbytes, false);
  refill(buf.zb, c.zoff * 4, zbytes, false);
  refill(buf.zo, c.zoff * 4, zbytes, true);
  std::uint8_t* pf = buf.cf.at(c.coff);
  std::uint8_t* pb = buf.cb.at(c.coff);
  auto* qf = reinterpret_cast<float*>(buf.zf.at(c.zoff * 4));
  auto* qb = reinterpret_cast<float*>(buf.zb.at(c.zoff * 4));
  if (cbytes) std::memcpy(pf, f.data(), cbytes);
  if (cbytes) std::memcpy(pb, b.data(), cbytes);
  if (zbytes) std::memcpy(qf, zf.data(), zbytes);
  if (zbytes) std::memcpy(qb, zb.data(), zbytes);
  std::uint8_t* po = buf.co.at(c.coff);
  auto* qo = reinterpret_cast<float*>(buf.zo.at(c.zoff * 4));
  switch (c.alias) {
    case Alias::none:
      break;
    case Alias::front:
      po = pf, qo = qf;
      break;
    case Alias::back:
      po = pb, qo = qb;
      break;
    case Alias::mixed:
      po = pf, qo = qb;
      break;
  }
  run(pf, qf, pb, qb, po, qo);
}

std::string describe(const BlendCase& c) {
  static const char* kAliasNames[] = {"none", "out=front", "out=back", "colour=front,depth=back"};
  return std::string(to_string(c.fmt)) + " n=" + std::to_string(c.n) +
         " colour offset=" + std::to_string(c.coff) + "B depth offset=" + std::to_string(c.zoff) +
         " alias=" + kAliasNames[static_cast<int>(c.alias)];
}

// Byte offsets of the colour start: whole pixels and, below a pixel, every offset the format's
// alignment allows (any byte for rgba8).
std::vector<std::size_t> colour_offsets(ColorFormat fmt) {
  const std::size_t bpp = bytes_per_pixel(fmt), step = fmt == ColorFormat::rgba8     ? 1
                                                       : fmt == ColorFormat::rgba16f ? 2
                                                                                     : 4;
  return {0, step, 2 * step, 3 * step, bpp, 2 * bpp + step, 3 * bpp};
}

const ColorFormat kFormats[] = {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f};

enum class Kernel { z, over };

void check_blends(Kernel kernel) {
  Rng rng(kernel == Kernel::z ? 11 : 12);
  for (const ColorFormat fmt : kFormats) {
    const std::size_t bpp = bytes_per_pixel(fmt);
    const auto f = random_colour(fmt, kMaxLen, rng), b = random_colour(fmt, kMaxLen, rng);
    const auto zf = random_depth(kMaxLen, rng), zb = random_depth(kMaxLen, rng);
    BlendBuffers want(kMaxLen * bpp + 64, kMaxLen * 4 + 64),
        got(kMaxLen * bpp + 64, kMaxLen * 4 + 64);
    const auto offsets = colour_offsets(fmt);
    int bad = 0;
    for (std::int64_t n = 0; n <= kMaxLen && bad < 5; ++n) {
      for (std::size_t oi = 0; oi < offsets.size(); ++oi) {
        for (const Alias alias : kAliases) {
          const BlendCase c{fmt, n, offsets[oi], oi % 4, alias};
          if (kernel == Kernel::z) {
            run_blend(c, f, b, zf, zb, want,
                      [&](auto cf, auto qf, auto cb, auto qb, auto co, auto qo) {
                        scalar::blend_z(fmt, cf, qf, cb, qb, co, qo, n);
                      });
            run_blend(c, f, b, zf, zb, got,
                      [&](auto cf, auto qf, auto cb, auto qb, auto co, auto qo) {
                        simd::blend_z(fmt, cf, qf, cb, qb, co, qo, n);
                      });
          } else {
            run_blend(c, f, b, zf, zb, want, [&](auto cf, auto, auto cb, auto, auto co, auto) {
              scalar::blend_over(fmt, cf, cb, co, n);
            });
            run_blend(c, f, b, zf, zb, got, [&](auto cf, auto, auto cb, auto, auto co, auto) {
              simd::blend_over(fmt, cf, cb, co, n);
            });
          }
          const std::size_t cl = static_cast<std::size_t>(n) * bpp,
                            zl = 4 * static_cast<std::size_t>(n);
          auto same_colour = [&](Arena& x, Arena& y) {
            return kernel == Kernel::z ? same_window(x, y, c.coff, cl)
                                       : same_blended_colour(fmt, x, y, c.coff, cl);
          };
          const bool same = same_colour(want.cf, got.cf) && same_colour(want.cb, got.cb) &&
                            same_colour(want.co, got.co) &&
                            same_window(want.zf, got.zf, 4 * c.zoff, zl) &&
                            same_window(want.zb, got.zb, 4 * c.zoff, zl) &&
                            same_window(want.zo, got.zo, 4 * c.zoff, zl);
          if (!same && ++bad <= 5) ADD_FAILURE() << "differs from scalar: " << describe(c);
        }
      }
    }
  }
}

TEST(KernelsSimd, BlendZMatchesScalar) {
  for_each_target([] { check_blends(Kernel::z); });
}

TEST(KernelsSimd, BlendOverMatchesScalar) {
  for_each_target([] { check_blends(Kernel::over); });
}

TEST(KernelsSimd, BlendDepthMatchesScalar) {
  for_each_target([] {
    Rng rng(13);
    const auto zf = random_depth(kMaxLen, rng), zb = random_depth(kMaxLen, rng);
    int bad = 0;
    for (std::int64_t n = 0; n <= kMaxLen && bad < 5; ++n) {
      for (std::size_t off = 0; off < 4; ++off) {
        for (const Alias alias : {Alias::none, Alias::front, Alias::back}) {
          const std::size_t len = 4 * static_cast<std::size_t>(n) + 64;
          Arena w[3] = {Arena(len), Arena(len), Arena(len)};
          Arena g[3] = {Arena(len), Arena(len), Arena(len)};
          for (Arena* a : {w, g}) {
            auto* f = reinterpret_cast<float*>(a[0].at(4 * off));
            auto* b = reinterpret_cast<float*>(a[1].at(4 * off));
            std::memcpy(f, zf.data(), static_cast<std::size_t>(n) * 4);
            std::memcpy(b, zb.data(), static_cast<std::size_t>(n) * 4);
            float* o = alias == Alias::front  ? f
                       : alias == Alias::back ? b
                                              : reinterpret_cast<float*>(a[2].at(4 * off));
            if (a == w)
              scalar::blend_depth(f, b, o, n);
            else
              simd::blend_depth(f, b, o, n);
          }
          bool same = true;
          for (int k = 0; k < 3; ++k)
            same = same && same_window(w[k], g[k], 4 * off, 4 * static_cast<std::size_t>(n));
          if (!same && ++bad <= 5)
            ADD_FAILURE() << "n=" << n << " offset=" << off << " alias=" << static_cast<int>(alias);
        }
      }
    }
  });
}

// The load's depth codes and fragment bits: every length to 1000, unaligned starts, far planes
// at +infinity, 1 and 0.5 (depths at, below and beyond them, NaN among them), stale bits and codes
// in the outputs beforehand.
TEST(KernelsSimd, DepthCodesMatchScalar) {
  for_each_target([] {
    Rng rng(17);
    std::vector<float> z = random_depth(kMaxLen + 4, rng);
    for (std::size_t i = 0; i < z.size(); i += 7) z[i] = special_float(rng);
    int bad = 0;
    for (const float far : {kInf, 1.0f, 0.5f}) {
      for (std::int64_t n = 0; n <= kMaxLen && bad < 5; ++n) {
        for (std::size_t off = 0; off < 4; ++off) {
          const auto words = static_cast<std::size_t>((n + 63) / 64);
          std::vector<float> cw(static_cast<std::size_t>(n), 7.0f), cs = cw;
          std::vector<std::uint64_t> bw(words, ~std::uint64_t{0}), bs = bw;
          const std::int64_t aw = scalar::depth_codes(z.data() + off, far, cw.data(), bw.data(), n);
          const std::int64_t as = simd::depth_codes(z.data() + off, far, cs.data(), bs.data(), n);
          bool same = aw == as && bw == bs;
          for (std::size_t i = 0; same && i < cw.size(); ++i)
            same = std::bit_cast<std::uint32_t>(cw[i]) == std::bit_cast<std::uint32_t>(cs[i]);
          std::int64_t expected = 0;
          for (std::int64_t i = 0; i < n; ++i)
            expected += z[off + static_cast<std::size_t>(i)] < far;
          same = same && aw == expected;
          if (!same && ++bad <= 5)
            ADD_FAILURE() << "far=" << far << " n=" << n << " offset=" << off;
        }
      }
    }
  });
}

// Depth quantisation and its inverse: every length to 1000, unaligned starts, u16 and u24 steps
// over depth ranges from [0, 1] to one far from 0, depths at both ends of the range and +infinity
// among them; both against the scalar loops bit for bit, and the codes against DepthCodec's rule
// of one value (floor in double, as an int64).
TEST(KernelsSimd, DepthQuantisationMatchesScalar) {
  struct Range {
    double near, far, steps;
  };
  const Range ranges[] = {{0.0, 1.0, 65534.0},
                          {0.0, 1.0, 16777214.0},
                          {-3.5, 1e4, 16777214.0},
                          {1e6, 1e6 + 7.25, 65534.0}};
  for_each_target([&] {
    Rng rng(23);
    int bad = 0;
    for (const Range& r : ranges) {
      const double scale = r.steps / (r.far - r.near), inverse = (r.far - r.near) / r.steps;
      std::vector<float> z(kMaxLen + 4);
      for (std::size_t i = 0; i < z.size(); ++i) {
        const double u = rng.uniform();
        float v = static_cast<float>(r.near + u * (r.far - r.near));
        v = std::min(std::max(v, static_cast<float>(r.near)), static_cast<float>(r.far));
        if (v < r.near) v = std::nextafter(v, kInf);  // the float nearest near may lie below it
        if (v > r.far) v = std::nextafter(v, -kInf);
        z[i] = i % 9 == 0 ? kInf : v;
      }
      for (std::int64_t n = 0; n <= kMaxLen && bad < 5; ++n) {
        for (std::size_t off = 0; off < 4; ++off) {
          std::vector<float> qs(z.begin() + static_cast<std::ptrdiff_t>(off),
                                z.begin() + static_cast<std::ptrdiff_t>(off + n));
          std::vector<float> qv = qs;
          scalar::quantise_depths(qs.data(), n, r.near, scale);
          simd::quantise_depths(qv.data(), n, r.near, scale);
          bool same = true;
          for (std::int64_t i = 0; same && i < n; ++i) {
            const float in = z[off + static_cast<std::size_t>(i)];
            const float want = in == kInf ? kInf
                                          : static_cast<float>(static_cast<std::int64_t>(
                                                (static_cast<double>(in) - r.near) * scale + 0.5));
            same = std::bit_cast<std::uint32_t>(qs[i]) == std::bit_cast<std::uint32_t>(qv[i]) &&
                   std::bit_cast<std::uint32_t>(qs[i]) == std::bit_cast<std::uint32_t>(want);
          }
          std::vector<float> ds = qs, dv = qs;
          scalar::dequantise_depths(ds.data(), n, r.near, inverse);
          simd::dequantise_depths(dv.data(), n, r.near, inverse);
          for (std::int64_t i = 0; same && i < n; ++i) {
            const float want =
                qs[i] == kInf ? kInf
                              : static_cast<float>(r.near + static_cast<double>(qs[i]) * inverse);
            same = std::bit_cast<std::uint32_t>(ds[i]) == std::bit_cast<std::uint32_t>(dv[i]) &&
                   std::bit_cast<std::uint32_t>(ds[i]) == std::bit_cast<std::uint32_t>(want);
          }
          if (!same && ++bad <= 5)
            ADD_FAILURE() << "near=" << r.near << " far=" << r.far << " n=" << n
                          << " offset=" << off;
        }
      }
    }
  });
}

// Over mode's colour codes: every format, every length to 1000, unaligned starts, stale bits in
// the output beforehand; pixels all zero (+0 and -0 channels), active with a single channel set,
// and NaN, infinities and -0 placed alone so that each flag is seen set and clear.
TEST(KernelsSimd, ColourCodesMatchScalar) {
  for_each_target([] {
    int bad = 0;
    for (const ColorFormat f : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
      Rng rng(23);
      const std::size_t bpp = bytes_per_pixel(f), size = bpp / 4;
      const std::size_t pixels = kMaxLen + 4;
      int saw_negative_zero = 0, saw_nonfinite = 0;
      for (const int variant : {0, 1, 2}) {
        // variant 0: finite values and zeros only; 1: one -0 somewhere; 2: specials anywhere
        std::vector<std::byte> px(pixels * bpp);
        for (std::size_t i = 0; i < pixels; ++i) {
          const int kind = static_cast<int>(rng.below(4));  // 0: zero pixel, 1: one channel
          for (std::size_t c = 0; c < 4; ++c) {
            std::uint32_t v = 0;
            if (kind == 2 || (kind == 1 && c == i % 4)) {
              if (f == ColorFormat::rgba8)
                v = static_cast<std::uint32_t>(rng.below(256));
              else if (f == ColorFormat::rgba16f)
                v = variant == 2 ? special_half(rng)
                                 : float_to_half(static_cast<float>(rng.uniform()));
              else
                v = std::bit_cast<std::uint32_t>(variant == 2 ? special_float(rng)
                                                              : static_cast<float>(rng.uniform()));
            } else if (f != ColorFormat::rgba8 && rng.below(3) == 0 && variant == 2) {
              v = 1u << (8 * size - 1);  // -0
            }
            std::memcpy(px.data() + i * bpp + c * size, &v, size);
          }
        }
        if (variant == 1 && f != ColorFormat::rgba8) {
          const std::uint32_t neg = 1u << (8 * size - 1);
          std::memcpy(px.data() + (pixels / 2) * bpp + 2 * size, &neg, size);
        }
        for (std::int64_t n = 0; n <= kMaxLen && bad < 5; n += n < 160 ? 1 : 7) {
          for (std::size_t off = 0; off < 4; ++off) {
            const auto words = static_cast<std::size_t>((n + 63) / 64);
            std::vector<std::uint64_t> bw(words, ~std::uint64_t{0}), bs = bw;
            ColourScan sw, ss;
            const std::byte* at = px.data() + off * bpp;
            const std::int64_t aw = scalar::colour_codes(f, at, bw.data(), n, sw);
            const std::int64_t as = simd::colour_codes(f, at, bs.data(), n, ss);
            std::int64_t expected = 0;
            for (std::int64_t i = 0; i < n; ++i) {
              bool any = false;
              for (std::size_t c = 0; c < 4; ++c) {
                std::uint32_t v = 0;
                std::memcpy(&v, at + static_cast<std::size_t>(i) * bpp + c * size, size);
                if (f != ColorFormat::rgba8) v &= (1u << (8 * size - 1)) - 1;
                any = any || v != 0;
              }
              expected += any;
            }
            saw_negative_zero += ss.negative_zero;
            saw_nonfinite += ss.nonfinite;
            const bool same = aw == as && aw == expected && bw == bs &&
                              sw.negative_zero == ss.negative_zero && sw.nonfinite == ss.nonfinite;
            if (!same && ++bad <= 5)
              ADD_FAILURE() << to_string(f) << " variant " << variant << " n=" << n
                            << " offset=" << off << ": count " << aw << "/" << as << "/" << expected
                            << ", -0 " << sw.negative_zero << "/" << ss.negative_zero
                            << ", nonfinite " << sw.nonfinite << "/" << ss.nonfinite;
          }
        }
      }
      if (f != ColorFormat::rgba8) {  // both flags were exercised, set and clear
        EXPECT_GT(saw_negative_zero, 0) << to_string(f);
        EXPECT_GT(saw_nonfinite, 0) << to_string(f);
      }
    }
  });
}

// Each special channel value alone among finite pixels, at every position of lengths up to 80
// and every start: the flags say exactly what it is (infinity alone is non-finite, -0 alone is
// -0, the largest finite value and a negative denormal are neither), as the scalar rule does.
TEST(KernelsSimd, ColourCodesFlagEachSpecialAlone) {
  for_each_target([] {
    int bad = 0;
    for (const ColorFormat f : {ColorFormat::rgba16f, ColorFormat::rgba32f}) {
      const std::size_t bpp = bytes_per_pixel(f), size = bpp / 4;
      const bool half = f == ColorFormat::rgba16f;
      struct Special {
        std::uint32_t bits;
        bool negative_zero, nonfinite;
      };
      const std::vector<Special> specials =
          half ? std::vector<Special>{{0x7c00, false, true},  {0xfc00, false, true},
                                      {0x7e00, false, true},  {0x8000, true, false},
                                      {0x7bff, false, false}, {0x8001, false, false}}
               : std::vector<Special>{{0x7f800000u, false, true},  {0xff800000u, false, true},
                                      {0x7fc00000u, false, true},  {0x80000000u, true, false},
                                      {0x7f7fffffu, false, false}, {0x80000001u, false, false}};
      const std::uint32_t quarter = half ? 0x3400u : std::bit_cast<std::uint32_t>(0.25f), zero = 0;
      const std::size_t pixels = 84;
      std::vector<std::byte> px(pixels * bpp);
      for (std::size_t i = 0; i < pixels * 4; ++i)
        std::memcpy(px.data() + i * size, i % 3 ? &quarter : &zero, size);
      for (const Special& sp : specials)
        for (std::int64_t n = 1; n <= 80 && bad < 5; ++n)
          for (std::size_t off = 0; off < 4; ++off)
            for (std::int64_t at = 0; at < n; ++at) {
              std::vector<std::byte> buf = px;
              const std::size_t channel = static_cast<std::size_t>(at) % 4;
              std::memcpy(buf.data() + (off + static_cast<std::size_t>(at)) * bpp + channel * size,
                          &sp.bits, size);
              const auto words = static_cast<std::size_t>((n + 63) / 64);
              std::vector<std::uint64_t> bw(words), bs(words);
              ColourScan sw, ss;
              const std::byte* p = buf.data() + off * bpp;
              const std::int64_t aw = scalar::colour_codes(f, p, bw.data(), n, sw);
              const std::int64_t as = simd::colour_codes(f, p, bs.data(), n, ss);
              const bool same = aw == as && bw == bs && ss.negative_zero == sp.negative_zero &&
                                ss.nonfinite == sp.nonfinite &&
                                sw.negative_zero == sp.negative_zero &&
                                sw.nonfinite == sp.nonfinite;
              if (!same && ++bad <= 5)
                ADD_FAILURE() << to_string(f) << " special 0x" << std::hex << sp.bits << std::dec
                              << " n=" << n << " offset=" << off << " at " << at << ": -0 "
                              << ss.negative_zero << ", nonfinite " << ss.nonfinite;
            }
    }
  });
}

// over_own_rgba32f (over onto a rank's own pixels, looked at as it reads them) against blend_over
// and colour_codes of the scalar kernels, own in front and behind, the output separate and in
// place of the other side, lengths 0 to 1000 at unaligned starts; own pixels empty, finite, with
// one -0, and with any specials (NaN, infinities, -0, denormals); the scalar twin alike.
TEST(KernelsSimd, OverOwnMatchesBlendAndColourCodes) {
  for_each_target([] {
    Rng rng(31);
    constexpr std::size_t bpp = sizeof(Rgba32f);
    int bad = 0;
    for (const int variant : {0, 1, 2}) {
      std::vector<std::uint8_t> own = random_colour(ColorFormat::rgba32f, kMaxLen + 4, rng);
      const std::vector<std::uint8_t> other = random_colour(ColorFormat::rgba32f, kMaxLen + 4, rng);
      if (variant < 2) {
        for (std::size_t i = 0; i < kMaxLen + 4; ++i)
          for (std::size_t c = 0; c < 4; ++c) {
            const float v = rng.below(3) == 0 ? 0.0f : static_cast<float>(rng.uniform());
            std::memcpy(&own[i * bpp + 4 * c], &v, 4);
          }
        if (variant == 1) {
          const float neg = -0.0f;
          std::memcpy(&own[(kMaxLen / 2) * bpp + 8], &neg, 4);
        }
      }
      for (std::int64_t n = 0; n <= kMaxLen && bad < 5; n += n < 160 ? 1 : 7)
        for (std::size_t off = 0; off < 3; ++off)
          for (const bool own_front : {false, true})
            for (const bool in_place : {false, true}) {
              const std::size_t len = static_cast<std::size_t>(n) * bpp, start = off * 4;
              Arena o(len + 64), x(len + 64), want(len + 64), got(len + 64), twin(len + 64);
              std::memcpy(o.at(start), own.data() + off * bpp, len);
              std::memcpy(x.at(start), other.data() + off * bpp, len);
              const auto* op = reinterpret_cast<const float*>(o.at(start));
              const auto* xp = reinterpret_cast<const float*>(x.at(start));
              scalar::blend_over(ColorFormat::rgba32f, own_front ? op : xp, own_front ? xp : op,
                                 want.at(start), n);
              std::vector<std::uint64_t> bits(static_cast<std::size_t>((n + 63) / 64) + 1);
              ColourScan ws, gs, ts;
              const std::int64_t wa =
                  scalar::colour_codes(ColorFormat::rgba32f, op, bits.data(), n, ws);
              auto run = [&](Arena& out, ColourScan& scan, auto kernel) {
                float* to = reinterpret_cast<float*>(out.at(start));
                if (in_place) {
                  std::memcpy(out.at(start), xp, len);
                  return kernel(op, to, to, scan);
                }
                return kernel(op, xp, to, scan);
              };
              const std::int64_t ga =
                  run(got, gs, [&](const float* a, const float* b, float* to, ColourScan& sc) {
                    return simd::over_own_rgba32f(a, b, to, n, own_front, sc);
                  });
              const std::int64_t ta =
                  run(twin, ts, [&](const float* a, const float* b, float* to, ColourScan& sc) {
                    return scalar::over_own_rgba32f(a, b, to, n, own_front, sc);
                  });
              const bool same = same_blended_colour(ColorFormat::rgba32f, want, got, start, len) &&
                                same_blended_colour(ColorFormat::rgba32f, want, twin, start, len) &&
                                ga == wa && ta == wa && gs.negative_zero == ws.negative_zero &&
                                gs.nonfinite == ws.nonfinite &&
                                ts.negative_zero == ws.negative_zero &&
                                ts.nonfinite == ws.nonfinite;
              if (!same && ++bad <= 5)
                ADD_FAILURE() << "variant " << variant << " n=" << n << " offset=" << off
                              << (own_front ? " own in front" : " own behind")
                              << (in_place ? " in place" : "") << ": active " << wa << "/" << ga
                              << "/" << ta << ", -0 " << ws.negative_zero << "/" << gs.negative_zero
                              << ", nonfinite " << ws.nonfinite << "/" << gs.nonfinite;
            }
    }
  });
}

// Every pair of formats, at lengths 0 to 1000 and unaligned starts, in separate buffers and, where
// the destination is not wider, in place with the destination at or before the source (the
// in-place packing of collectives/sparse.cpp).
TEST(KernelsSimd, ConvertMatchesScalar) {
  for_each_target([] {
    Rng rng(14);
    for (const ColorFormat from : kFormats) {
      const auto src = random_colour(from, kMaxLen, rng);
      const std::size_t sb = bytes_per_pixel(from);
      for (const ColorFormat to : kFormats) {
        const std::size_t db = bytes_per_pixel(to);
        int bad = 0;
        for (std::int64_t n = 0; n <= kMaxLen && bad < 5; ++n) {
          const std::size_t nb = static_cast<std::size_t>(n);
          for (const std::size_t off : colour_offsets(from)) {
            // Separate buffers; the destination offset differs from the source's.
            Arena ws(nb * sb + 64), wd(nb * db + 64), gs(nb * sb + 64), gd(nb * db + 64);
            std::memcpy(ws.at(off), src.data(), nb * sb);
            std::memcpy(gs.at(off), src.data(), nb * sb);
            const std::size_t doff = (off + db) % (2 * db);
            scalar::convert_pixels(from, ws.at(off), to, wd.at(doff), n);
            simd::convert_pixels(from, gs.at(off), to, gd.at(doff), n);
            if ((!same_window(wd, gd, doff, nb * db) || !same_window(ws, gs, off, nb * sb)) &&
                ++bad <= 5)
              ADD_FAILURE() << to_string(from) << " -> " << to_string(to) << " n=" << n
                            << " offset=" << off;
            if (db > sb) continue;
            // In place: destination at the source, and a little before it.
            for (const std::size_t back : {std::size_t{0}, db, 3 * sb + 1}) {
              if (back > off + 64) continue;
              Arena wi(nb * sb + 128), gi(nb * sb + 128);
              std::memcpy(wi.at(64 + off), src.data(), nb * sb);
              std::memcpy(gi.at(64 + off), src.data(), nb * sb);
              scalar::convert_pixels(from, wi.at(64 + off), to, wi.at(64 + off - back), n);
              simd::convert_pixels(from, gi.at(64 + off), to, gi.at(64 + off - back), n);
              // Only the destination range is defined after an in-place conversion.
              if (std::memcmp(wi.at(64 + off - back), gi.at(64 + off - back), nb * db) != 0 &&
                  ++bad <= 5)
                ADD_FAILURE() << "in place " << to_string(from) << " -> " << to_string(to)
                              << " n=" << n << " offset=" << off << " back=" << back;
            }
          }
        }
      }
    }
  });
}

// The magnitude scan of the non-finite checks against a plain loop: every length 0 to 1000 at
// every start 0 to 3, words mostly below the limit, with one word at, just below or just above it
// (sign set or not) at every position of short runs, for 32- and 16-bit words.
TEST(KernelsSimd, AnyAbsAtLeastMatchesLoop) {
  Rng rng(19);
  auto check = [&](auto word, auto limit) {
    using W = decltype(word);
    constexpr W sign = W{1} << (8 * sizeof(W) - 1);
    std::vector<W> v(1004);
    auto plain = [&](const W* p, std::size_t n) {
      for (std::size_t i = 0; i < n; ++i)
        if (static_cast<W>(p[i] & ~sign) >= limit) return true;
      return false;
    };
    for (auto& x : v) x = static_cast<W>(rng.next() % limit) | (rng.next() % 2 ? sign : 0);
    for (std::size_t start = 0; start < 4; ++start)
      for (std::size_t n = 0; n <= 1000; ++n)
        ASSERT_EQ(simd::any_abs_at_least(v.data() + start, n, limit), plain(v.data() + start, n))
            << "start " << start << " n " << n;
    for (std::size_t n = 1; n <= 40; ++n)
      for (std::size_t at = 0; at < n; ++at)
        for (const W bad : {W(limit), W(limit - 1), W(limit + 1), W(limit | sign), W(~W{0})}) {
          const W keep = v[at + 1];
          v[at + 1] = bad;
          ASSERT_EQ(simd::any_abs_at_least(v.data() + 1, n, limit), plain(v.data() + 1, n))
              << "n " << n << " at " << at << " word " << std::uint64_t{bad};
          v[at + 1] = keep;
        }
  };
  for_each_target([&] {
    check(std::uint32_t{0}, std::uint32_t{0x7f800000u});
    check(std::uint32_t{0}, std::uint32_t{0x477ff000u});
    check(std::uint16_t{0}, std::uint16_t{0x7c00u});
  });
}

// The conversion into unorm8 that also checks its source: the same bytes as floats_to_unorm8 and
// the same answer as any_abs_at_least, on every target, lengths 0 to 1000 from unaligned starts,
// with a bad word (at, just below and above the limit, negative, NaN) at every position of short
// runs, and converting in place (destination at the source).
TEST(KernelsSimd, CheckedUnorm8MatchesConversionAndScan) {
  Rng rng(23);
  std::vector<float> v(1004);
  for (auto& x : v) x = special_float(rng);
  for (auto& x : v)
    if (!std::isfinite(x)) x = 0.25f;  // the bad words come below, one at a time
  for_each_target([&] {
    for (const std::uint32_t limit : {0x7f800000u, 0x477ff000u}) {
      auto same = [&](const float* p, std::size_t n, const std::string& what) {
        std::vector<std::uint8_t> want(n + 1, 7), got(n + 1, 7);
        simd::floats_to_unorm8(p, want.data(), n);
        const bool bad = simd::floats_to_unorm8_checked(p, got.data(), n, limit);
        ASSERT_EQ(got, want) << what;
        ASSERT_EQ(bad, simd::any_abs_at_least(reinterpret_cast<const std::uint32_t*>(p), n, limit))
            << what;
        ASSERT_EQ(scalar::floats_to_unorm8_checked(p, got.data(), n, limit), bad) << what;
        ASSERT_EQ(got, want) << what;
      };
      for (std::size_t start = 0; start < 4; ++start)
        for (std::size_t n = 0; n <= 1000; ++n)
          same(v.data() + start, n, "start " + std::to_string(start) + " n " + std::to_string(n));
      for (std::size_t n = 1; n <= 40; ++n)
        for (std::size_t at = 0; at < n; ++at)
          for (const std::uint32_t bad :
               {limit, limit - 1, limit + 1, limit | 0x80000000u, 0x7fc00000u, ~0u}) {
            const float keep = v[at + 1];
            v[at + 1] = std::bit_cast<float>(bad);
            same(v.data() + 1, n, "n " + std::to_string(n) + " at " + std::to_string(at));
            v[at + 1] = keep;
          }
      // In place: the bytes land over the floats they come from.
      std::vector<float> w(v.begin(), v.begin() + 333), copy = w;
      w[100] = std::bit_cast<float>(limit);
      copy[100] = w[100];
      std::vector<std::uint8_t> want(copy.size());
      simd::floats_to_unorm8(copy.data(), want.data(), copy.size());
      ASSERT_TRUE(simd::floats_to_unorm8_checked(
          w.data(), reinterpret_cast<std::uint8_t*>(w.data()), w.size(), limit));
      ASSERT_EQ(0, std::memcmp(w.data(), want.data(), want.size()));
    }
  });
}

// Halves into unorm8 with the check: the bytes of widening to float and converting that (every
// half bit pattern, on every target, lengths 0 to 1000 from unaligned starts), the answer of
// any_abs_at_least, a bad half (at, just below and above the limit, negative, a NaN) at every
// position of short runs, and in place (the bytes over the halves they come from).
TEST(KernelsSimd, CheckedHalvesToUnorm8MatchConversionAndScan) {
  std::vector<std::uint16_t> all(1 << 16);
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<std::uint16_t>(i);
  Rng rng(29);
  std::vector<std::uint16_t> v(1004);
  for (auto& x : v) x = static_cast<std::uint16_t>(rng.next() % 0x7c00 | (rng.next() % 2) << 15);
  auto reference = [](const std::uint16_t* h, std::size_t n) {
    std::vector<float> f(n);
    for (std::size_t i = 0; i < n; ++i) f[i] = half_to_float(h[i]);
    std::vector<std::uint8_t> b(n + 1, 7);
    scalar::floats_to_unorm8(f.data(), b.data(), n);
    return b;
  };
  for_each_target([&] {
    for (const std::uint16_t limit : {std::uint16_t{0x7c00}, std::uint16_t{0x7bff}}) {
      auto same = [&](const std::uint16_t* p, std::size_t n, const std::string& what) {
        std::vector<std::uint8_t> got(n + 1, 7);
        const bool bad = simd::halves_to_unorm8_checked(p, got.data(), n, limit);
        ASSERT_EQ(got, reference(p, n)) << what;
        ASSERT_EQ(bad, simd::any_abs_at_least(p, n, limit)) << what;
      };
      same(all.data(), all.size(), "every half");
      for (std::size_t start = 0; start < 4; ++start)
        for (std::size_t n = 0; n <= 1000; ++n)
          same(v.data() + start, n, "start " + std::to_string(start) + " n " + std::to_string(n));
      for (std::size_t n = 1; n <= 40; ++n)
        for (std::size_t at = 0; at < n; ++at)
          for (const std::uint16_t bad :
               {limit, static_cast<std::uint16_t>(limit - 1), static_cast<std::uint16_t>(limit + 1),
                static_cast<std::uint16_t>(limit | 0x8000), std::uint16_t{0x7e00},
                std::uint16_t{0xffff}}) {
            const std::uint16_t keep = v[at + 1];
            v[at + 1] = bad;
            same(v.data() + 1, n, "n " + std::to_string(n) + " at " + std::to_string(at));
            v[at + 1] = keep;
          }
      std::vector<std::uint16_t> w(v.begin(), v.begin() + 333);
      w[100] = limit;
      const auto want = reference(w.data(), w.size());
      ASSERT_TRUE(simd::halves_to_unorm8_checked(
          w.data(), reinterpret_cast<std::uint8_t*>(w.data()), w.size(), limit));
      ASSERT_EQ(0, std::memcmp(w.data(), want.data(), w.size()));
    }
  });
}

// The unorm8 steps on their own, against the rules: a million random float bit patterns and the
// neighbourhood of every rounding boundary (k + 1/2) / 255, and all 256 bytes the other way.
TEST(KernelsSimd, Unorm8MatchesRules) {
  std::vector<float> v;
  Rng rng(15);
  for (int i = 0; i < 1 << 20; ++i) v.push_back(special_float(rng));
  for (int k = 0; k <= 256; ++k) {
    float x = (static_cast<float>(k) - 0.5f) / 255.0f;
    for (int u = 0; u < 8; ++u) x = std::nextafter(x, -1.0f);
    for (int u = 0; u < 16; ++u, x = std::nextafter(x, 2.0f)) v.push_back(x);
  }
  std::vector<std::uint8_t> bytes(256);
  for (int i = 0; i < 256; ++i) bytes[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  for_each_target([&] {
    std::vector<std::uint8_t> got(v.size());
    simd::floats_to_unorm8(v.data(), got.data(), v.size());
    int bad = 0;
    for (std::size_t i = 0; i < v.size(); ++i)
      if (got[i] != to_unorm8(v[i]) && ++bad <= 5)
        ADD_FAILURE() << "to_unorm8(" << v[i] << ") = " << int(got[i]) << ", want "
                      << int(to_unorm8(v[i]));
    std::vector<float> w(256);
    simd::unorm8_to_floats(bytes.data(), w.data(), 256);
    for (std::uint32_t i = 0; i < 256; ++i)
      ASSERT_EQ(std::bit_cast<std::uint32_t>(w[i]), std::bit_cast<std::uint32_t>(from_unorm8(i)))
          << i;
    // And into halves in one step (64 rgba8 pixels hold every byte).
    std::vector<std::uint16_t> h(256);
    simd::convert_pixels(ColorFormat::rgba8, bytes.data(), ColorFormat::rgba16f, h.data(), 64);
    for (std::uint32_t i = 0; i < 256; ++i) ASSERT_EQ(h[i], float_to_half(from_unorm8(i))) << i;
  });
}

// The public entry points give the scalar bits whichever implementation they use.
TEST(KernelsSimd, EntryPointsMatchScalar) {
  Rng rng(16);
  constexpr std::int64_t n = 4099;
  for (const ColorFormat fmt : kFormats) {
    const auto f = random_colour(fmt, n, rng), b = random_colour(fmt, n, rng);
    const auto zf = random_depth(n, rng), zb = random_depth(n, rng);
    std::vector<std::uint8_t> c1(f.size()), c2(f.size());
    std::vector<float> z1(n), z2(n);
    blend_z(fmt, f.data(), zf.data(), b.data(), zb.data(), c1.data(), z1.data(), n);
    scalar::blend_z(fmt, f.data(), zf.data(), b.data(), zb.data(), c2.data(), z2.data(), n);
    EXPECT_EQ(c1, c2) << to_string(fmt);
    EXPECT_EQ(std::memcmp(z1.data(), z2.data(), 4 * n), 0) << to_string(fmt);
    blend_over(fmt, f.data(), b.data(), c1.data(), n);
    scalar::blend_over(fmt, f.data(), b.data(), c2.data(), n);
    EXPECT_EQ(c1, c2) << to_string(fmt);
    blend_depth(zf.data(), zb.data(), z1.data(), n);
    scalar::blend_depth(zf.data(), zb.data(), z2.data(), n);
    EXPECT_EQ(std::memcmp(z1.data(), z2.data(), 4 * n), 0);
    for (const ColorFormat to : kFormats) {
      std::vector<std::uint8_t> d1(n * bytes_per_pixel(to)), d2(d1.size());
      convert_pixels(fmt, f.data(), to, d1.data(), n);
      scalar::convert_pixels(fmt, f.data(), to, d2.data(), n);
      EXPECT_EQ(d1, d2) << to_string(fmt) << " -> " << to_string(to);
    }
  }
}

}  // namespace
}  // namespace numacomp
