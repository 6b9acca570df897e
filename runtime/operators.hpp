// Compositing operators on premultiplied RGBA (Porter and Duff's `over`) and the depth test.
// Header-only so the engine's hot loops inline them; the range kernels live in operators.cpp.
#pragma once

#include <cstdint>

#include "runtime/image.hpp"

namespace numacomp {

enum class Mode : std::uint8_t {
  z,      // depth test: nearer wins; on equal depth the fragment earlier in visibility order wins
  over,   // premultiplied over, front to back in visibility order
  depth,  // depth only: the nearest depth wins, no colour travels or is blended (docs/SPARSE.md)
};
std::string_view to_string(Mode m);
Mode parse_mode(std::string_view s);

// round(t / 255) for 0 <= t <= 65025 (= 255 * 255), exactly. Ties cannot occur: t/255 = n + 1/2
// would need 2t = 255(2n + 1), an even number equal to an odd one. The shift form is the classic
// exact division trick (t + 128 + ((t + 128) >> 8)) >> 8, checked for every t in the tests.
constexpr std::uint32_t div255_round(std::uint32_t t) {
  return (t + 128u + ((t + 128u) >> 8)) >> 8;
}

// rgba8 over. The rounding rule: out = f + round((255 - f.a) * b / 255) per channel, where round is
// to nearest (never a tie, see div255_round), so the only error is one rounding of the exact
// rational (255 - f.a) * b / 255 and it is unbiased. The sum saturates at 255, which only happens
// for out-of-range premultiplied input (colour > alpha); for valid input f + (1 - f.a) b <= 1.
// Identities hold exactly: empty over b == b, f over empty == f, opaque f over b == f.
constexpr std::uint8_t over8(std::uint8_t f, std::uint8_t fa, std::uint8_t b) {
  const std::uint32_t s = f + div255_round((255u - fa) * b);
  return static_cast<std::uint8_t>(s > 255u ? 255u : s);
}
constexpr Rgba8 over(Rgba8 f, Rgba8 b) {
  return {over8(f.r, f.a, b.r), over8(f.g, f.a, b.g), over8(f.b, f.a, b.b), over8(f.a, f.a, b.a)};
}

// rgba32f over: out = f + (1 - f.a) * b, evaluated as written (the build disables FMA contraction
// so every rank, strategy and device rounds the same two operations the same way).
inline Rgba32f over(Rgba32f f, Rgba32f b) {
  const float t = 1.0f - f.a;
  return {f.r + t * b.r, f.g + t * b.g, f.b + t * b.b, f.a + t * b.a};
}

// rgba16f over: widen to float, blend as rgba32f, round to nearest even half once.
Rgba16f over(Rgba16f f, Rgba16f b);

// Range kernels. `front` is earlier in visibility order than `back`. `out` may alias either input.
void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n);

// Depth test over a range: the front fragment wins when zf <= zb (so ties go to the front).
// Depth must be NaN-free here (the engine maps NaN to +infinity on input). Outputs may alias
// inputs.
void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n);

// Depth mode over a range (depth only): zout = zf <= zb ? zf : zb, so ties go to the front.
// NaN-free, as blend_z. Outputs may alias inputs.
void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n);

}  // namespace numacomp
