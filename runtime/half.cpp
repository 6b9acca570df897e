#include "runtime/half.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#include <immintrin.h>
#define NUMACOMP_HALF_X86 1
#endif

namespace numacomp {

namespace {

#if NUMACOMP_HALF_X86
constexpr int kRound = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;

// Eight values at a time; a group holding a NaN, and the tail, go through Imath, whose NaNs keep
// their payload where F16C would quiet signalling ones, so every input gives Imath's bits.
__attribute__((target("avx,f16c"))) void halves_to_floats_f16c(const std::uint16_t* h, float* f,
                                                               std::size_t n) {
  const __m128i exp_mask = _mm_set1_epi16(0x7c00), mant_mask = _mm_set1_epi16(0x03ff),
                zero = _mm_setzero_si128();
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(h + i));
    const __m128i nan = _mm_andnot_si128(_mm_cmpeq_epi16(_mm_and_si128(v, mant_mask), zero),
                                         _mm_cmpeq_epi16(_mm_and_si128(v, exp_mask), exp_mask));
    if (_mm_movemask_epi8(nan)) {
      for (std::size_t j = i; j < i + 8; ++j) f[j] = half_to_float(h[j]);
    } else {
      _mm256_storeu_ps(f + i, _mm256_cvtph_ps(v));
    }
  }
  for (; i < n; ++i) f[i] = half_to_float(h[i]);
}

__attribute__((target("avx,f16c"))) void floats_to_halves_f16c(const float* f, std::uint16_t* h,
                                                               std::size_t n) {
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 v = _mm256_loadu_ps(f + i);
    if (_mm256_movemask_ps(_mm256_cmp_ps(v, v, _CMP_UNORD_Q))) {
      for (std::size_t j = i; j < i + 8; ++j) h[j] = float_to_half(f[j]);
    } else {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(h + i), _mm256_cvtps_ph(v, kRound));
    }
  }
  for (; i < n; ++i) h[i] = float_to_half(f[i]);
}

// From CPUID directly: clang's __builtin_cpu_supports does not know "f16c". AVX needs the
// operating system to save the YMM registers too (OSXSAVE, then XCR0 bits 1 and 2).
bool detect_f16c() {
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid(1, &a, &b, &c, &d)) return false;
  const bool osxsave = c & (1u << 27), avx = c & (1u << 28), f16c = c & (1u << 29);
  if (!osxsave || !avx || !f16c) return false;
  unsigned lo = 0, hi = 0;
  __asm__("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (lo & 6u) == 6u;
}
#endif

}  // namespace

bool half_hardware() {
#if NUMACOMP_HALF_X86
  static const bool hw = detect_f16c();
  return hw;
#else
  return false;
#endif
}

void halves_to_floats(const std::uint16_t* h, float* f, std::size_t n) {
#if NUMACOMP_HALF_X86
  if (half_hardware()) return halves_to_floats_f16c(h, f, n);
#endif
  for (std::size_t i = 0; i < n; ++i) f[i] = half_to_float(h[i]);
}

void floats_to_halves(const float* f, std::uint16_t* h, std::size_t n) {
#if NUMACOMP_HALF_X86
  if (half_hardware()) return floats_to_halves_f16c(f, h, n);
#endif
  for (std::size_t i = 0; i < n; ++i) h[i] = float_to_half(f[i]);
}

}  // namespace numacomp
