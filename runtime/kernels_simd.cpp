// The vectorised range kernels of runtime/kernels.hpp, written once with Google Highway and
// compiled for every x86 (or other) instruction set Highway targets; HWY_DYNAMIC_DISPATCH picks
// the best the CPU has at the first call. Each kernel computes exactly what its scalar
// counterpart does (runtime/pixel_rules.hpp) lane by lane: integer rules in integer lanes, float
// rules one IEEE operation per intrinsic (the build disables FMA contraction, so a Mul followed by
// an Add stays two roundings), the depth test as the same `<=` comparison. Tails shorter than a
// vector go through the scalar rules.
//
// Aliasing: a blend's output may be either input at the same position. Every vector step loads
// all its inputs before it stores, and steps never read what an earlier step wrote, so that
// holds. The rgba32f -> rgba8 conversion may run in place with the destination at or before the
// source: a step stores bytes below the next step's first source byte, so forward order is safe.

#include <bit>
#include <cstring>
#include <limits>

#include "runtime/half.hpp"
#include "runtime/kernels.hpp"
#include "runtime/operators.hpp"
#include "runtime/pixel_rules.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "runtime/kernels_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace numacomp {
namespace HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;

// The single-lane fallback target cannot split a lane (BitCast to narrower lanes, per-block
// broadcasts), so it runs the scalar rules throughout; every other target has 128 bits or more.
#define NUMACOMP_VECTOR (HWY_TARGET != HWY_SCALAR)

// --- scalar tails -------------------------------------------------------------------------------

template <class P>
void z_tail(const std::uint8_t* cf, const float* zf, const std::uint8_t* cb, const float* zb,
            std::uint8_t* co, float* zo, std::int64_t i, std::int64_t n) {
  for (; i < n; ++i) {
    const bool front = front_wins(zf[i], zb[i]);
    const std::size_t at = static_cast<std::size_t>(i) * sizeof(P);
    std::memmove(co + at, (front ? cf : cb) + at, sizeof(P));
    zo[i] = front ? zf[i] : zb[i];
  }
}

template <class P>
void over_tail(const std::uint8_t* f, const std::uint8_t* b, std::uint8_t* o, std::int64_t i,
               std::int64_t n) {
  for (; i < n; ++i) {
    const std::size_t at = static_cast<std::size_t>(i) * sizeof(P);
    P pf, pb;
    std::memcpy(&pf, f + at, sizeof(P));
    std::memcpy(&pb, b + at, sizeof(P));
    const P r = over(pf, pb);
    std::memcpy(o + at, &r, sizeof(P));
  }
}

// --- depth --------------------------------------------------------------------------------------

void Depth(const float* zf, const float* zb, float* zo, std::int64_t n) {
  std::int64_t i = 0;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> d;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));
    for (; i + N <= n; i += N) {
      const auto a = hn::LoadU(d, zf + i), b = hn::LoadU(d, zb + i);
      hn::StoreU(hn::IfThenElse(a <= b, a, b), d, zo + i);
    }
  }
#endif
  for (; i < n; ++i) zo[i] = nearer_depth(zf[i], zb[i]);
}

// --- depth test with colour
// -----------------------------------------------------------------------
//
// Colour travels as 32-bit lanes, P per pixel (rgba8 1, rgba16f 2, rgba32f 4): one vector of N
// depths selects P colour vectors. The comparison mask of pixel p drives lanes P p .. P p + P - 1,
// so colour vector k takes lane l's mask from pixel k N / P + l / P, one lane permutation.

template <class Pixel>
void ZColor(const void* cfv, const float* zf, const void* cbv, const float* zb, void* cov,
            float* zo, std::int64_t n) {
  [[maybe_unused]] constexpr int P = static_cast<int>(sizeof(Pixel) / 4);
  const auto* cf = static_cast<const std::uint8_t*>(cfv);
  const auto* cb = static_cast<const std::uint8_t*>(cbv);
  auto* co = static_cast<std::uint8_t*>(cov);
  std::int64_t i = 0;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> df;
    const hn::RebindToUnsigned<decltype(df)> du;
    const hn::RebindToSigned<decltype(df)> di;
    const hn::Repartition<std::uint8_t, decltype(du)> d8;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(df));
    if (N >= P) {
      constexpr int kShift = P == 1 ? 0 : P == 2 ? 1 : 2;
      const auto lane_pixel = hn::ShiftRight<kShift>(hn::Iota(di, 0));
      for (; i + N <= n; i += N) {
        const auto a = hn::LoadU(df, zf + i), b = hn::LoadU(df, zb + i);
        const auto m = a <= b;
        const auto mv = hn::BitCast(du, hn::VecFromMask(df, m));
        for (int k = 0; k < P; ++k) {
          const std::size_t at = static_cast<std::size_t>(i * P + k * N) * 4;
          const auto f = hn::BitCast(du, hn::LoadU(d8, cf + at));
          const auto g = hn::BitCast(du, hn::LoadU(d8, cb + at));
          auto sel = mv;
          if constexpr (P > 1) {
            const auto idx = hn::Add(lane_pixel, hn::Set(di, static_cast<std::int32_t>(k * N / P)));
            sel = hn::TableLookupLanes(mv, hn::IndicesFromVec(du, idx));
          }
          hn::StoreU(hn::BitCast(d8, hn::IfThenElse(hn::MaskFromVec(sel), f, g)), d8, co + at);
        }
        hn::StoreU(hn::IfThenElse(m, a, b), df, zo + i);
      }
    }
  }
#endif
  z_tail<Pixel>(cf, zf, cb, zb, co, zo, i, n);
}

void ZRgba8(const void* cf, const float* zf, const void* cb, const float* zb, void* co, float* zo,
            std::int64_t n) {
  ZColor<Rgba8>(cf, zf, cb, zb, co, zo, n);
}
void ZRgba16f(const void* cf, const float* zf, const void* cb, const float* zb, void* co, float* zo,
              std::int64_t n) {
  ZColor<Rgba16f>(cf, zf, cb, zb, co, zo, n);
}
void ZRgba32f(const void* cf, const float* zf, const void* cb, const float* zb, void* co, float* zo,
              std::int64_t n) {
  ZColor<Rgba32f>(cf, zf, cb, zb, co, zo, n);
}

// --- over
// -----------------------------------------------------------------------------------------

// rgba8: one 32-bit lane per pixel, split into its even channels (r, b) and odd channels (g, a)
// as 16-bit lanes, so over8's arithmetic runs on 16-bit lanes without overflow: (255 - fa) * b is
// at most 65025, div255_round's t + 128 + ((t + 128) >> 8) at most 65407, f + round(...) at most
// 510 before the saturation at 255.
void Over8(const void* fv, const void* bv, void* ov, std::int64_t n) {
  const auto* f = static_cast<const std::uint8_t*>(fv);
  const auto* b = static_cast<const std::uint8_t*>(bv);
  auto* o = static_cast<std::uint8_t*>(ov);
  std::int64_t i = 0;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<std::uint32_t> du;
    const hn::Repartition<std::uint16_t, decltype(du)> dw;
    const hn::Repartition<std::uint8_t, decltype(du)> d8;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(du));
    const auto low = hn::Set(du, 0x00ff00ffu);
    const auto c128 = hn::Set(dw, std::uint16_t{128}), c255 = hn::Set(dw, std::uint16_t{255});
    const auto blend = [&](auto fc, auto inv, auto bc) {  // over8 on 16-bit lanes
      const auto u = hn::Add(hn::Mul(inv, bc), c128);
      const auto q = hn::ShiftRight<8>(hn::Add(u, hn::ShiftRight<8>(u)));
      return hn::Min(hn::Add(fc, q), c255);
    };
    for (; i + N <= n; i += N) {
      const std::size_t at = static_cast<std::size_t>(i) * 4;
      const auto F = hn::BitCast(du, hn::LoadU(d8, f + at));
      const auto B = hn::BitCast(du, hn::LoadU(d8, b + at));
      const auto fa = hn::ShiftRight<24>(F);
      const auto inv = hn::BitCast(dw, hn::Sub(low, hn::Or(fa, hn::ShiftLeft<16>(fa))));
      const auto even =
          blend(hn::BitCast(dw, hn::And(F, low)), inv, hn::BitCast(dw, hn::And(B, low)));
      const auto odd = blend(hn::BitCast(dw, hn::And(hn::ShiftRight<8>(F), low)), inv,
                             hn::BitCast(dw, hn::And(hn::ShiftRight<8>(B), low)));
      const auto r = hn::Or(hn::BitCast(du, even), hn::ShiftLeft<8>(hn::BitCast(du, odd)));
      hn::StoreU(hn::BitCast(d8, r), d8, o + at);
    }
  }
#endif
  over_tail<Rgba8>(f, b, o, i, n);
}

// rgba32f: four float lanes per pixel, so every 128-bit block is one pixel and the block-wise
// broadcast of lane 3 gives each lane its pixel's alpha.
void Over32(const float* f, const float* b, float* o, std::int64_t n) {
  std::int64_t i = 0;  // pixels
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> d;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));  // a multiple of 4
    const auto one = hn::Set(d, 1.0f);
    for (; 4 * i + N <= 4 * n; i += N / 4) {
      const auto F = hn::LoadU(d, f + 4 * i), B = hn::LoadU(d, b + 4 * i);
      const auto t = hn::Sub(one, hn::Broadcast<3>(F));
      hn::StoreU(hn::Add(F, hn::Mul(t, B)), d, o + 4 * i);
    }
  }
#endif
  over_tail<Rgba32f>(reinterpret_cast<const std::uint8_t*>(f),
                     reinterpret_cast<const std::uint8_t*>(b), reinterpret_cast<std::uint8_t*>(o),
                     i, n);
}

// Over32 with one side a rank's own input pixels, looked at as ColourCodes looks at them while
// they are in registers: the same running minimum (-0) and maximum of the magnitudes (non-finite
// channels), and the empty pixels counted a vector at a time (both 64-bit halves of a pixel's
// magnitudes zero), so the pass costs no read beyond the blend's own.
template <bool kOwnFront>
std::int64_t OverOwn32(const float* own, const float* other, float* o, std::int64_t n,
                       ColourScan& scan) {
  std::int64_t i = 0, active = 0;  // pixels
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> d;
    const hn::RebindToUnsigned<decltype(d)> du;
    const hn::Repartition<std::int32_t, decltype(d)> di;
    const hn::Repartition<std::uint64_t, decltype(d)> d64;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));  // a multiple of 4
    const auto one = hn::Set(d, 1.0f);
    const auto mag = hn::Set(du, 0x7fffffffu);
    auto low = hn::Zero(di);
    auto high = hn::Zero(du);
    auto empty = hn::Zero(d64);  // two a pixel with no active channel
    for (; 4 * i + N <= 4 * n; i += N / 4) {
      const auto O = hn::LoadU(d, own + 4 * i), X = hn::LoadU(d, other + 4 * i);
      const auto F = kOwnFront ? O : X, B = kOwnFront ? X : O;
      const auto t = hn::Sub(one, hn::Broadcast<3>(F));
      hn::StoreU(hn::Add(F, hn::Mul(t, B)), d, o + 4 * i);
      const auto v = hn::BitCast(du, O);
      const auto a = hn::And(v, mag);
      low = hn::Min(low, hn::BitCast(di, v));
      high = hn::Max(high, a);
      const auto a64 = hn::BitCast(d64, a);
      const auto none = hn::Eq(hn::Or(a64, hn::Shuffle01(a64)), hn::Zero(d64));
      empty = hn::Sub(empty, hn::VecFromMask(d64, none));  // all ones: minus -1
    }
    if (!hn::AllFalse(di, hn::Eq(low, hn::Set(di, std::numeric_limits<std::int32_t>::min()))))
      scan.negative_zero = true;
    if (!hn::AllFalse(du, hn::Gt(high, hn::Set(du, 0x7f7fffffu)))) scan.nonfinite = true;
    active = i - static_cast<std::int64_t>(hn::GetLane(hn::SumOfLanes(d64, empty)) / 2);
  }
#endif
  return active +
         scalar::over_own_rgba32f(own + 4 * i, other + 4 * i, o + 4 * i, n - i, kOwnFront, scan);
}

// rgba16f: each pixel's halves widened to four float lanes (exact), blended as Over32 does, and
// narrowed with round to nearest even, which is what the scalar rule does through Imath for every
// NaN-free input (0 x infinity gives the default quiet NaN, which both narrow alike). Steps with a
// NaN input, and the tail, run the scalar kernel itself. Only where the instruction set converts
// halves natively (F16C: AVX2 and AVX-512 targets); elsewhere Highway emulates the conversions, so
// the chunked scalar path runs instead.
#undef NUMACOMP_F16_LANES
#if NUMACOMP_VECTOR && HWY_ARCH_X86 && HWY_TARGET < HWY_SSE4 && !defined(HWY_DISABLE_F16C)
#define NUMACOMP_F16_LANES 1
#else
#define NUMACOMP_F16_LANES 0
#endif
void Over16(const void* fv, const void* bv, void* ov, std::int64_t n) {
#if NUMACOMP_F16_LANES
  const auto* f = static_cast<const hwy::float16_t*>(fv);
  const auto* b = static_cast<const hwy::float16_t*>(bv);
  auto* o = static_cast<hwy::float16_t*>(ov);
  const hn::ScalableTag<float> d;
  const hn::Rebind<hwy::float16_t, decltype(d)> dh;
  const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));  // a multiple of 4
  const hn::Rebind<std::int16_t, decltype(d)> di;
  const auto one = hn::Set(d, 1.0f);
  const auto magnitude = hn::Set(di, 0x7fff), inf = hn::Set(di, 0x7c00);
  const auto* fi = static_cast<const std::int16_t*>(fv);
  const auto* bi = static_cast<const std::int16_t*>(bv);
  std::int64_t i = 0;  // pixels
  for (; 4 * i + N <= 4 * n; i += N / 4) {
    // A NaN half keeps its payload bits in the scalar rule, where the hardware widening quiets
    // signalling ones: steps with a NaN input take the scalar rule (rare: inputs are finite).
    const auto nan = hn::Or(hn::Gt(hn::And(hn::LoadU(di, fi + 4 * i), magnitude), inf),
                            hn::Gt(hn::And(hn::LoadU(di, bi + 4 * i), magnitude), inf));
    if (!hn::AllFalse(di, nan)) {
      scalar::blend_over(ColorFormat::rgba16f, f + 4 * i, b + 4 * i, o + 4 * i, N / 4);
      continue;
    }
    const auto F = hn::PromoteTo(d, hn::LoadU(dh, f + 4 * i));
    const auto B = hn::PromoteTo(d, hn::LoadU(dh, b + 4 * i));
    const auto t = hn::Sub(one, hn::Broadcast<3>(F));
    hn::StoreU(hn::DemoteTo(dh, hn::Add(F, hn::Mul(t, B))), dh, o + 4 * i);
  }
  if (i < n) scalar::blend_over(ColorFormat::rgba16f, f + 4 * i, b + 4 * i, o + 4 * i, n - i);
#else
  kernels_detail::over_rgba16f(fv, bv, ov, n, Over32);
#endif
}

// --- unorm8 <-> float
// -----------------------------------------------------------------------------

// v / 255 in float lanes for bytes widened to int32 lanes, correctly rounded: with FMA without a
// division, q = v * (1/255) corrected once by its fused residual, which equals the quotient for
// every v in 0..255 (the kernel tests check all 256).
template <class DF, class VI>
HWY_INLINE hn::Vec<DF> Unorm8Quotient(DF df, VI bytes) {
  const auto v = hn::ConvertTo(df, bytes);
  const auto k255 = hn::Set(df, 255.0f);
#if HWY_NATIVE_FMA
  const auto r = hn::Set(df, 1.0f / 255.0f);
  const auto q = hn::Mul(v, r);
  return hn::MulAdd(hn::NegMulAdd(q, k255, v), r, q);
#else
  return hn::Div(v, k255);
#endif
}

void Unorm8ToFloats(const std::uint8_t* s, float* d, std::size_t n) {
  std::size_t i = 0;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> df;
    const hn::Rebind<std::int32_t, decltype(df)> di;
    const hn::Rebind<std::uint8_t, decltype(df)> d8;
    const std::size_t N = hn::Lanes(df);
    for (; i + N <= n; i += N)
      hn::StoreU(Unorm8Quotient(df, hn::PromoteTo(di, hn::LoadU(d8, s + i))), df, d + i);
  }
#endif
  for (; i < n; ++i) {  // d need not be aligned for float
    const float v = from_unorm8(s[i]);
    std::memcpy(d + i, &v, sizeof v);
  }
}

// rgba8 -> rgba16f channels: the quotient above narrowed with round to nearest even, as
// float_to_half does for every finite float. Where the instruction set converts halves natively;
// elsewhere channel by channel through the scalar rules.
void Unorm8ToHalves(const std::uint8_t* s, std::uint16_t* d, std::size_t n) {
  std::size_t i = 0;
#if NUMACOMP_F16_LANES
  {
    const hn::ScalableTag<float> df;
    const hn::Rebind<std::int32_t, decltype(df)> di;
    const hn::Rebind<std::uint8_t, decltype(df)> d8;
    const hn::Rebind<hwy::float16_t, decltype(df)> dh;
    const std::size_t N = hn::Lanes(df);
    auto* h = reinterpret_cast<hwy::float16_t*>(d);
    for (; i + N <= n; i += N)
      hn::StoreU(hn::DemoteTo(dh, Unorm8Quotient(df, hn::PromoteTo(di, hn::LoadU(d8, s + i)))), dh,
                 h + i);
  }
#endif
  for (; i < n; ++i) d[i] = float_to_half(from_unorm8(s[i]));
}

// Float lanes to unorm8 bytes (stored at d): clamped with comparisons rather than Min/Max, whose
// NaN results differ between instruction sets (NaN fails `v > 0` and becomes 0, as in to_unorm8);
// the truncating conversion cannot overflow (0.5 <= v * 255 + 0.5 <= 255.5).
template <class DF>
HWY_INLINE void StoreUnorm8(DF df, hn::Vec<DF> v, std::uint8_t* d) {
  const hn::Rebind<std::int32_t, DF> di;
  const hn::Rebind<std::uint8_t, DF> d8;
  const auto zero = hn::Zero(df), one = hn::Set(df, 1.0f);
  v = hn::IfThenElse(v > zero, v, zero);
  v = hn::IfThenElse(v < one, v, one);
  const auto q = hn::ConvertTo(di, hn::Add(hn::Mul(v, hn::Set(df, 255.0f)), hn::Set(df, 0.5f)));
  hn::StoreU(hn::DemoteTo(d8, q), d8, d);
}

// Floats to unorm8 through StoreUnorm8. With kCheck, also whether some source bit pattern, sign
// cleared, is at least `limit`, from the same loads.
template <bool kCheck>
bool FloatsToUnorm8Impl(const float* s, std::uint8_t* d, std::size_t n, std::uint32_t limit) {
  std::size_t i = 0;
  bool any = false;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> df;
    const hn::Rebind<std::int32_t, decltype(df)> di;
    const std::size_t N = hn::Lanes(df);
    // Cleared of its sign, every pattern compares the same signed as unsigned.
    const auto abs = hn::Set(di, 0x7fffffff),
               below = hn::Set(di, static_cast<std::int32_t>(limit - 1));
    auto acc = hn::Zero(di);
    for (; i + N <= n; i += N) {
      auto v = hn::LoadU(df, s + i);
      if constexpr (kCheck)
        acc = hn::Or(acc, hn::VecFromMask(di, hn::Gt(hn::And(hn::BitCast(di, v), abs), below)));
      StoreUnorm8(df, v, d + i);
    }
    if constexpr (kCheck) any = !hn::AllFalse(di, hn::Ne(acc, hn::Zero(di)));
  }
#endif
  for (; i < n; ++i) {
    float v;
    std::memcpy(&v, s + i, sizeof v);
    if constexpr (kCheck) any |= (std::bit_cast<std::uint32_t>(v) & 0x7fffffffu) >= limit;
    const std::uint8_t u = to_unorm8(v);
    std::memcpy(d + i, &u, 1);
  }
  return any;
}

void FloatsToUnorm8(const float* s, std::uint8_t* d, std::size_t n) {
  FloatsToUnorm8Impl<false>(s, d, n, 1);
}

// rgba16f -> rgba8 channels: each half widened (exact) and converted as FloatsToUnorm8Impl does
// (a NaN half widens to a NaN, which becomes 0 there as in the scalar rule, whatever its payload).
// With kCheck, also whether some half, sign cleared, is at least `limit`, from the same loads. In
// place with d at or before s (in bytes) as above: a step stores below the next step's loads.
template <bool kCheck>
bool HalvesToUnorm8Impl(const std::uint16_t* s, std::uint8_t* d, std::size_t n,
                        std::uint16_t limit) {
  std::size_t i = 0;
  bool any = false;
#if NUMACOMP_F16_LANES
  {
    const hn::ScalableTag<float> df;
    const hn::Rebind<std::int16_t, decltype(df)> dw;
    const hn::Rebind<hwy::float16_t, decltype(df)> dh;
    const std::size_t N = hn::Lanes(df);
    const auto abs = hn::Set(dw, 0x7fff), below = hn::Set(dw, static_cast<std::int16_t>(limit - 1));
    const auto* w = reinterpret_cast<const std::int16_t*>(s);
    const auto* h = reinterpret_cast<const hwy::float16_t*>(s);
    auto acc = hn::Zero(dw);
    for (; i + N <= n; i += N) {
      if constexpr (kCheck)
        acc = hn::Or(acc, hn::VecFromMask(dw, hn::Gt(hn::And(hn::LoadU(dw, w + i), abs), below)));
      StoreUnorm8(df, hn::PromoteTo(df, hn::LoadU(dh, h + i)), d + i);
    }
    if constexpr (kCheck) any = !hn::AllFalse(dw, hn::Ne(acc, hn::Zero(dw)));
  }
#endif
  for (; i < n; ++i) {
    const std::uint16_t b = s[i];
    if constexpr (kCheck) any |= (b & 0x7fffu) >= limit;
    d[i] = to_unorm8(half_to_float(b));
  }
  return any;
}

// --- magnitudes ---------------------------------------------------------------------------------

// Whether any of n words, sign bit cleared, is at least `limit` (a float or half whose magnitude
// reaches it is what the non-finite checks look for). T: the signed word type (int32_t, int16_t);
// cleared of its sign, every word compares the same signed as unsigned.
template <class T>
bool AnyAbsAtLeast(const void* pv, std::size_t n, T limit) {
  const auto* p = static_cast<const T*>(pv);
  constexpr T kAbs = std::numeric_limits<T>::max();
  std::size_t i = 0;
  bool any = false;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<T> d;
    const std::size_t N = hn::Lanes(d);
    const auto abs = hn::Set(d, kAbs), below = hn::Set(d, static_cast<T>(limit - 1));
    auto acc = hn::Zero(d);
    for (; i + N <= n; i += N)
      acc = hn::Or(acc, hn::VecFromMask(d, hn::Gt(hn::And(hn::LoadU(d, p + i), abs), below)));
    any = !hn::AllFalse(d, hn::MaskFromVec(acc));
  }
#endif
  for (; i < n; ++i) any |= static_cast<T>(p[i] & kAbs) >= limit;
  return any;
}
bool AnyAbsAtLeast32K(const void* p, std::size_t n, std::uint32_t limit) {
  return AnyAbsAtLeast<std::int32_t>(p, n, static_cast<std::int32_t>(limit));
}
bool AnyAbsAtLeast16K(const void* p, std::size_t n, std::uint16_t limit) {
  return AnyAbsAtLeast<std::int16_t>(p, n, static_cast<std::int16_t>(limit));
}

// --- activity bits ------------------------------------------------------------------------------

#if NUMACOMP_VECTOR
// Activity bits `m` of `pixels` pixels (at most 64, dividing 64) from pixel i on.
void put_bits(std::uint64_t* bits, std::int64_t i, std::uint64_t m, std::int64_t pixels) {
  if (pixels < 64) m &= (std::uint64_t{1} << pixels) - 1;
  bits[i >> 6] |= m << (i & 63);
}

template <class D, class M>
std::uint64_t mask_word(D d, M mask) {
  std::uint8_t packed[8] = {};
  hn::StoreMaskBits(d, mask, packed);
  std::uint64_t m;
  std::memcpy(&m, packed, sizeof m);
  return m;
}

// The activity bits of pixels [i, n) in vectors of N pixels (N dividing 64), `mask(j)` giving the
// mask bits of the vector at pixel j: the bits of 64 pixels gathered before their word is stored,
// then single vectors. Returns the first pixel left for the scalar tail.
template <class F>
std::int64_t gather_bits(std::uint64_t* bits, std::int64_t i, std::int64_t n, std::int64_t N,
                         F&& mask) {
  for (; i + 64 <= n; i += 64) {
    std::uint64_t m = 0;
    for (std::int64_t j = 0; j < 64; j += N) m |= mask(i + j) << j;
    bits[i >> 6] = m;
  }
  for (; i + N <= n; i += N) put_bits(bits, i, mask(i), N);
  return i;
}
#endif

// --- depth codes --------------------------------------------------------------------------------

std::int64_t DepthCodes(const float* z, float far, float* code, std::uint64_t* bits,
                        std::int64_t n) {
  const std::int64_t words = (n + 63) / 64;
  for (std::int64_t w = 0; w < words; ++w) bits[w] = 0;
  std::int64_t i = 0;
#if NUMACOMP_VECTOR
  {
    const hn::ScalableTag<float> d;
    const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));
    if (N <= 64 && 64 % N == 0) {  // a vector's mask bits never straddle two words
      const auto vfar = hn::Set(d, far), empty = hn::Set(d, kEmptyDepth);
      i = gather_bits(bits, i, n, N, [&](std::int64_t j) {
        const auto v = hn::LoadU(d, z + j);
        const auto fragment = hn::Lt(v, vfar);  // false for NaN
        hn::StoreU(hn::IfThenElse(fragment, v, empty), d, code + j);
        return mask_word(d, fragment);
      });
    }
  }
#endif
  for (; i < n; ++i) {
    const bool fragment = z[i] < far;
    code[i] = fragment ? z[i] : kEmptyDepth;
    bits[i >> 6] |= static_cast<std::uint64_t>(fragment) << (i & 63);
  }
  std::int64_t count = 0;
  for (std::int64_t w = 0; w < words; ++w) count += std::popcount(bits[w]);
  return count;
}

// --- colour codes -------------------------------------------------------------------------------

std::int64_t ColourCodes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                         ColourScan& scan) {
  const auto* p = static_cast<const std::byte*>(px);
  const std::int64_t words = (n + 63) / 64;
  for (std::int64_t w = 0; w < words; ++w) bits[w] = 0;
  std::int64_t i = 0;
#if NUMACOMP_VECTOR
  switch (f) {
    case ColorFormat::rgba8: {  // a pixel per 32-bit lane: active when the word is not 0
      const hn::ScalableTag<std::uint32_t> d;
      const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));
      if (N > 64 || 64 % N != 0) break;
      i = gather_bits(bits, i, n, N, [&](std::int64_t j) {
        const auto v = hn::LoadU(d, reinterpret_cast<const std::uint32_t*>(p + 4 * j));
        return mask_word(d, hn::Ne(v, hn::Zero(d)));
      });
      break;
    }
    case ColorFormat::rgba16f: {  // a pixel per 64-bit lane, checked as four 16-bit lanes
      const hn::ScalableTag<std::uint64_t> d;
      const hn::Repartition<std::uint16_t, decltype(d)> h;
      const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));
      if (N > 64 || 64 % N != 0) break;
      const auto mag = hn::Set(d, 0x7fff7fff7fff7fffull);
      const auto sign = hn::Set(h, std::uint16_t{0x8000}),
                 mag16 = hn::Set(h, std::uint16_t{0x7fff});
      const auto finite_max = hn::Set(h, std::uint16_t{0x7bff});
      auto neg = hn::Zero(h), bad = hn::Zero(h);
      i = gather_bits(bits, i, n, N, [&](std::int64_t j) {
        const auto v = hn::LoadU(d, reinterpret_cast<const std::uint64_t*>(p + 8 * j));
        const auto c = hn::BitCast(h, v);
        neg = hn::Or(neg, hn::VecFromMask(h, hn::Eq(c, sign)));
        bad = hn::Or(bad, hn::VecFromMask(h, hn::Gt(hn::And(c, mag16), finite_max)));
        return mask_word(d, hn::Ne(hn::And(v, mag), hn::Zero(d)));
      });
      if (!hn::AllFalse(h, hn::Ne(neg, hn::Zero(h)))) scan.negative_zero = true;
      if (!hn::AllFalse(h, hn::Ne(bad, hn::Zero(h)))) scan.nonfinite = true;
      break;
    }
    case ColorFormat::rgba32f: {
      // Four 32-bit lanes a pixel, looked at as two 64-bit lanes (R|G and B|A with the signs
      // cleared): a pixel is active when either is not zero. The mask bits of 32 pixels (two a
      // pixel) gather in one word, which is then folded to one bit a pixel. -0 is the least
      // 32-bit integer (no other float's bits are as low), so a running signed minimum finds it,
      // and a running maximum of the magnitudes the non-finite channels: a vector costs a load
      // and four operations besides its mask bits.
      const hn::ScalableTag<std::uint32_t> d;
      const hn::Repartition<std::int32_t, decltype(d)> di;
      const hn::Repartition<std::uint64_t, decltype(d)> d64;
      const std::int64_t N = static_cast<std::int64_t>(hn::Lanes(d));  // a multiple of 4
      const std::int64_t P = N / 4;                                    // pixels a vector
      if (P > 32 || 32 % P != 0) break;
      const auto mag = hn::Set(d, 0x7fffffffu);
      auto low = hn::Zero(di);
      auto high = hn::Zero(d);
      // Mask bits 2j and 2j + 1 (the halves of pixel j) folded to bit j.
      auto fold = [](std::uint64_t m) {
        std::uint64_t t = (m | (m >> 1)) & 0x5555555555555555ull;
        t = (t | (t >> 1)) & 0x3333333333333333ull;
        t = (t | (t >> 2)) & 0x0f0f0f0f0f0f0f0full;
        t = (t | (t >> 4)) & 0x00ff00ff00ff00ffull;
        t = (t | (t >> 8)) & 0x0000ffff0000ffffull;
        return (t | (t >> 16)) & 0x00000000ffffffffull;
      };
      auto halves = [&](std::int64_t j) {  // the mask bits of the vector at pixel j
        const auto v = hn::LoadU(d, reinterpret_cast<const std::uint32_t*>(p + 16 * j));
        const auto a = hn::And(v, mag);
        low = hn::Min(low, hn::BitCast(di, v));
        high = hn::Max(high, a);
        const auto nonzero = hn::Ne(hn::BitCast(d64, a), hn::Zero(d64));
        if constexpr (HWY_MAX_BYTES <= 64) {  // at most eight 64-bit lanes: one byte of bits
          // (into a byte of its own: through mask_word's buffer the engine ran 1.2-1.4x slower)
          std::uint8_t b = 0;
          hn::StoreMaskBits(d64, nonzero, &b);
          return static_cast<std::uint64_t>(b);
        } else {
          return mask_word(d64, nonzero);
        }
      };
      for (; i + 32 <= n; i += 32) {
        std::uint64_t m = 0;
        for (std::int64_t j = 0; j < 32; j += P) m |= halves(i + j) << (2 * j);
        put_bits(bits, i, fold(m), 32);
      }
      for (; i + P <= n; i += P) put_bits(bits, i, fold(halves(i)), P);
      if (!hn::AllFalse(di, hn::Eq(low, hn::Set(di, std::numeric_limits<std::int32_t>::min()))))
        scan.negative_zero = true;
      if (!hn::AllFalse(d, hn::Gt(high, hn::Set(d, 0x7f7fffffu)))) scan.nonfinite = true;
      break;
    }
  }
#endif
  const std::size_t bpp = bytes_per_pixel(f);
  for (; i < n; ++i) {
    const bool active =
        kernels_detail::colour_active(f, p + static_cast<std::size_t>(i) * bpp, scan);
    bits[i >> 6] |= static_cast<std::uint64_t>(active) << (i & 63);
  }
  std::int64_t count = 0;
  for (std::int64_t w = 0; w < words; ++w) count += std::popcount(bits[w]);
  return count;
}

}  // namespace

// --- depth quantisation -------------------------------------------------------------------------

// scalar::quantise_depths and dequantise_depths lane by lane: floats promoted to doubles, the
// same operations in the same order, truncation toward zero (DemoteTo to int32, like the scalar
// cast for every code a checked depth gives), rounding to nearest back to float. Lanes holding
// +infinity compute from 0 and are replaced by +infinity.
void QuantiseDepths(float* z, std::int64_t n, double near, double scale, bool dequantise) {
  std::int64_t i = 0;
#if NUMACOMP_VECTOR && HWY_HAVE_FLOAT64
  const hn::ScalableTag<double> dd;
  const hn::Rebind<float, decltype(dd)> df;
  const hn::Rebind<std::int32_t, decltype(dd)> di;
  const hn::RebindToUnsigned<decltype(df)> du;
  const auto lanes = static_cast<std::int64_t>(hn::Lanes(dd));
  const auto vnear = hn::Set(dd, near), vscale = hn::Set(dd, scale), half = hn::Set(dd, 0.5);
  const auto inf = hn::Set(du, std::bit_cast<std::uint32_t>(kEmptyDepth));
  for (; i + lanes <= n; i += lanes) {
    const auto v = hn::LoadU(df, z + i);
    const auto empty = hn::RebindMask(df, hn::Eq(hn::BitCast(du, v), inf));
    const auto x = hn::PromoteTo(dd, hn::IfThenZeroElse(empty, v));
    const auto out =
        dequantise ? hn::DemoteTo(df, hn::Add(vnear, hn::Mul(x, vscale)))
                   : hn::ConvertTo(
                         df, hn::DemoteTo(di, hn::Add(hn::Mul(hn::Sub(x, vnear), vscale), half)));
    hn::StoreU(hn::IfThenElse(empty, v, out), df, z + i);
  }
#endif
  if (dequantise)
    scalar::dequantise_depths(z + i, n - i, near, scale);
  else
    scalar::quantise_depths(z + i, n - i, near, scale);
}

// Entry points named for HWY_EXPORT, which needs functions outside the anonymous namespace.
void DepthK(const float* zf, const float* zb, float* zo, std::int64_t n) {
  Depth(zf, zb, zo, n);
}
void ZRgba8K(const void* cf, const float* zf, const void* cb, const float* zb, void* co, float* zo,
             std::int64_t n) {
  ZRgba8(cf, zf, cb, zb, co, zo, n);
}
void ZRgba16fK(const void* cf, const float* zf, const void* cb, const float* zb, void* co,
               float* zo, std::int64_t n) {
  ZRgba16f(cf, zf, cb, zb, co, zo, n);
}
void ZRgba32fK(const void* cf, const float* zf, const void* cb, const float* zb, void* co,
               float* zo, std::int64_t n) {
  ZRgba32f(cf, zf, cb, zb, co, zo, n);
}
void Over8K(const void* f, const void* b, void* o, std::int64_t n) {
  Over8(f, b, o, n);
}
void Over32K(const float* f, const float* b, float* o, std::int64_t n) {
  Over32(f, b, o, n);
}
void Over16K(const void* f, const void* b, void* o, std::int64_t n) {
  Over16(f, b, o, n);
}
std::int64_t OverOwn32K(const float* own, const float* other, float* o, std::int64_t n,
                        bool own_front, ColourScan& scan) {
  return own_front ? OverOwn32<true>(own, other, o, n, scan)
                   : OverOwn32<false>(own, other, o, n, scan);
}
void Unorm8ToFloatsK(const std::uint8_t* s, float* d, std::size_t n) {
  Unorm8ToFloats(s, d, n);
}
void FloatsToUnorm8K(const float* s, std::uint8_t* d, std::size_t n) {
  FloatsToUnorm8(s, d, n);
}
bool FloatsToUnorm8CheckedK(const float* s, std::uint8_t* d, std::size_t n, std::uint32_t limit) {
  return FloatsToUnorm8Impl<true>(s, d, n, limit);
}
void Unorm8ToHalvesK(const std::uint8_t* s, std::uint16_t* d, std::size_t n) {
  Unorm8ToHalves(s, d, n);
}
void HalvesToUnorm8K(const std::uint16_t* s, std::uint8_t* d, std::size_t n) {
  HalvesToUnorm8Impl<false>(s, d, n, 1);
}
bool HalvesToUnorm8CheckedK(const std::uint16_t* s, std::uint8_t* d, std::size_t n,
                            std::uint16_t limit) {
  return HalvesToUnorm8Impl<true>(s, d, n, limit);
}
std::int64_t DepthCodesK(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n) {
  return DepthCodes(z, far, code, bits, n);
}
std::int64_t ColourCodesK(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan) {
  return ColourCodes(f, px, bits, n, scan);
}
void QuantiseDepthsK(float* z, std::int64_t n, double near, double scale, bool dequantise) {
  QuantiseDepths(z, n, near, scale, dequantise);
}
std::int64_t TargetK() {
  return HWY_TARGET;
}

}  // namespace HWY_NAMESPACE
}  // namespace numacomp
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace numacomp {

HWY_EXPORT(DepthK);
HWY_EXPORT(ZRgba8K);
HWY_EXPORT(ZRgba16fK);
HWY_EXPORT(ZRgba32fK);
HWY_EXPORT(Over8K);
HWY_EXPORT(Over32K);
HWY_EXPORT(Over16K);
HWY_EXPORT(OverOwn32K);
HWY_EXPORT(Unorm8ToFloatsK);
HWY_EXPORT(FloatsToUnorm8K);
HWY_EXPORT(FloatsToUnorm8CheckedK);
HWY_EXPORT(Unorm8ToHalvesK);
HWY_EXPORT(HalvesToUnorm8K);
HWY_EXPORT(HalvesToUnorm8CheckedK);
HWY_EXPORT(DepthCodesK);
HWY_EXPORT(ColourCodesK);
HWY_EXPORT(AnyAbsAtLeast32K);
HWY_EXPORT(AnyAbsAtLeast16K);
HWY_EXPORT(QuantiseDepthsK);
HWY_EXPORT(TargetK);

namespace {

void over32_dispatch(const float* f, const float* b, float* o, std::int64_t n) {
  HWY_DYNAMIC_DISPATCH(Over32K)(f, b, o, n);
}

}  // namespace

namespace simd {

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n) {
  if (n <= 0) return;
  switch (fmt) {
    case ColorFormat::rgba8:
      return HWY_DYNAMIC_DISPATCH(Over8K)(front, back, out, n);
    case ColorFormat::rgba16f:
      return HWY_DYNAMIC_DISPATCH(Over16K)(front, back, out, n);
    case ColorFormat::rgba32f:
      return over32_dispatch(static_cast<const float*>(front), static_cast<const float*>(back),
                             static_cast<float*>(out), n);
  }
}

std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan) {
  if (n <= 0) return 0;
  return HWY_DYNAMIC_DISPATCH(OverOwn32K)(own, other, out, n, own_front, scan);
}

void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n) {
  if (n <= 0) return;
  switch (fmt) {
    case ColorFormat::rgba8:
      return HWY_DYNAMIC_DISPATCH(ZRgba8K)(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba16f:
      return HWY_DYNAMIC_DISPATCH(ZRgba16fK)(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba32f:
      return HWY_DYNAMIC_DISPATCH(ZRgba32fK)(cf, zf, cb, zb, cout, zout, n);
  }
}

void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n) {
  if (n <= 0) return;
  HWY_DYNAMIC_DISPATCH(DepthK)(zf, zb, zout, n);
}

void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n) {
  HWY_DYNAMIC_DISPATCH(Unorm8ToFloatsK)(src, dst, n);
}

void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n) {
  HWY_DYNAMIC_DISPATCH(FloatsToUnorm8K)(src, dst, n);
}

bool floats_to_unorm8_checked(const float* src, std::uint8_t* dst, std::size_t n,
                              std::uint32_t limit) {
  return HWY_DYNAMIC_DISPATCH(FloatsToUnorm8CheckedK)(src, dst, n, limit);
}

bool halves_to_unorm8_checked(const std::uint16_t* src, std::uint8_t* dst, std::size_t n,
                              std::uint16_t limit) {
  return HWY_DYNAMIC_DISPATCH(HalvesToUnorm8CheckedK)(src, dst, n, limit);
}

// rgba16f <-> rgba8 in one step where the halves are aligned as their type (no float staging);
// every other pair, and halves that are not, through float in chunks.
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n) {
  const auto channels = 4 * static_cast<std::size_t>(n > 0 ? n : 0);
  if (from == ColorFormat::rgba16f && to == ColorFormat::rgba8 &&
      reinterpret_cast<std::uintptr_t>(src) % 2 == 0)
    return HWY_DYNAMIC_DISPATCH(HalvesToUnorm8K)(static_cast<const std::uint16_t*>(src),
                                                 static_cast<std::uint8_t*>(dst), channels);
  if (from == ColorFormat::rgba8 && to == ColorFormat::rgba16f &&
      reinterpret_cast<std::uintptr_t>(dst) % 2 == 0)
    return HWY_DYNAMIC_DISPATCH(Unorm8ToHalvesK)(static_cast<const std::uint8_t*>(src),
                                                 static_cast<std::uint16_t*>(dst), channels);
  kernels_detail::convert_pixels(from, src, to, dst, n, unorm8_to_floats, floats_to_unorm8);
}

std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n) {
  return HWY_DYNAMIC_DISPATCH(DepthCodesK)(z, far, code, bits, n);
}

std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan) {
  return HWY_DYNAMIC_DISPATCH(ColourCodesK)(f, px, bits, n, scan);
}

void quantise_depths(float* z, std::int64_t n, double near, double scale) {
  if (n > 0) HWY_DYNAMIC_DISPATCH(QuantiseDepthsK)(z, n, near, scale, false);
}
void dequantise_depths(float* code, std::int64_t n, double near, double scale) {
  if (n > 0) HWY_DYNAMIC_DISPATCH(QuantiseDepthsK)(code, n, near, scale, true);
}

bool any_abs_at_least(const std::uint32_t* words, std::size_t n, std::uint32_t limit) {
  return HWY_DYNAMIC_DISPATCH(AnyAbsAtLeast32K)(words, n, limit);
}
bool any_abs_at_least(const std::uint16_t* words, std::size_t n, std::uint16_t limit) {
  return HWY_DYNAMIC_DISPATCH(AnyAbsAtLeast16K)(words, n, limit);
}

std::string target_name() {
  return hwy::TargetName(HWY_DYNAMIC_DISPATCH(TargetK)());
}

}  // namespace simd

}  // namespace numacomp
#endif  // HWY_ONCE
