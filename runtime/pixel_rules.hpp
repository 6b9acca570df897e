// The per-pixel rules every compositing path follows: the CPU operators (runtime/operators.hpp),
// the colour conversions (runtime/image.cpp, collectives/sparse.cpp), the vectorised kernels
// (runtime/kernels_simd.cpp) and the CUDA kernels (collectives/cuda/blend_kernels.cu). One
// definition, compiled for host and device, so the paths cannot drift apart; the SIMD kernels,
// which cannot call these per lane, are tested bit for bit against them.
//
// Floating point: every operation is rounded separately to nearest even. The host build disables
// FMA contraction (-ffp-contract=off); device code uses the explicit _rn intrinsics, which nvcc
// never contracts into an FMA.
#pragma once

#include <cstdint>

#include "runtime/image.hpp"

#if defined(__CUDACC__)
#define NUMACOMP_HD __host__ __device__
#else
#define NUMACOMP_HD
#endif

namespace numacomp {

namespace rn {  // one IEEE operation each, rounded to nearest even, never fused

NUMACOMP_HD inline float add(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fadd_rn(a, b);
#else
  return a + b;
#endif
}
NUMACOMP_HD inline float sub(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fsub_rn(a, b);
#else
  return a - b;
#endif
}
NUMACOMP_HD inline float mul(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fmul_rn(a, b);
#else
  return a * b;
#endif
}
NUMACOMP_HD inline float div(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fdiv_rn(a, b);
#else
  return a / b;
#endif
}

}  // namespace rn

// round(t / 255) for 0 <= t <= 65025 (= 255 * 255), exactly. Ties cannot occur: t/255 = n + 1/2
// would need 2t = 255(2n + 1), an even number equal to an odd one. The shift form is the classic
// exact division trick (t + 128 + ((t + 128) >> 8)) >> 8, checked for every t in the tests.
NUMACOMP_HD constexpr std::uint32_t div255_round(std::uint32_t t) {
  return (t + 128u + ((t + 128u) >> 8)) >> 8;
}

// rgba8 over. The rounding rule: out = f + round((255 - f.a) * b / 255) per channel, where round is
// to nearest (never a tie, see div255_round), so the only error is one rounding of the exact
// rational (255 - f.a) * b / 255 and it is unbiased. The sum saturates at 255, which only happens
// for out-of-range premultiplied input (colour > alpha); for valid input f + (1 - f.a) b <= 1.
// Identities hold exactly: empty over b == b, f over empty == f, opaque f over b == f.
NUMACOMP_HD constexpr std::uint8_t over8(std::uint8_t f, std::uint8_t fa, std::uint8_t b) {
  const std::uint32_t s = f + div255_round((255u - fa) * b);
  return static_cast<std::uint8_t>(s > 255u ? 255u : s);
}
NUMACOMP_HD constexpr Rgba8 over(Rgba8 f, Rgba8 b) {
  return {over8(f.r, f.a, b.r), over8(f.g, f.a, b.g), over8(f.b, f.a, b.b), over8(f.a, f.a, b.a)};
}

// One channel of float over: f + t * b with t = 1 - f.a, the product and the sum rounded
// separately (so every rank, strategy and device rounds the same two operations the same way).
NUMACOMP_HD inline float over_channel(float f, float t, float b) {
  return rn::add(f, rn::mul(t, b));
}
NUMACOMP_HD inline float over_weight(float fa) {
  return rn::sub(1.0f, fa);
}

// rgba32f over: out = f + (1 - f.a) * b, evaluated as written.
NUMACOMP_HD inline Rgba32f over(Rgba32f f, Rgba32f b) {
  const float t = over_weight(f.a);
  return {over_channel(f.r, t, b.r), over_channel(f.g, t, b.g), over_channel(f.b, t, b.b),
          over_channel(f.a, t, b.a)};
}

// float -> unorm8: clamp to [0, 1] (NaN to 0), then truncate v * 255 + 0.5, the product and the
// sum rounded separately. Written as two selects (maxss/minss on x86): NaN fails `v > 0`.
NUMACOMP_HD inline std::uint8_t to_unorm8(float v) {
  v = v > 0.0f ? v : 0.0f;
  v = v < 1.0f ? v : 1.0f;
  return static_cast<std::uint8_t>(rn::add(rn::mul(v, 255.0f), 0.5f));
}

// unorm8 -> float: v / 255, one correctly rounded division (a multiplication by 1/255 would round
// twice and differ for some v).
NUMACOMP_HD inline float from_unorm8(std::uint32_t v) {
  return rn::div(static_cast<float>(v), 255.0f);
}

// The depth test: the front fragment wins when zf <= zb, so ties go to the front. The operands are
// NaN-free by contract (the engine maps NaN depth to +infinity on input).
NUMACOMP_HD constexpr bool front_wins(float zf, float zb) {
  return zf <= zb;
}
NUMACOMP_HD constexpr float nearer_depth(float zf, float zb) {
  return front_wins(zf, zb) ? zf : zb;
}

}  // namespace numacomp
