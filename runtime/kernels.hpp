// The range kernels behind blend_over, blend_z, blend_depth (runtime/operators.hpp) and the colour
// conversions (convert_pixels below, used by convert() and convert_colors()), in two
// implementations with the same contract and the same bits for every input:
//   scalar::  pixel by pixel through runtime/pixel_rules.hpp: the reference.
//   simd::    vectorised with Google Highway for the widest instruction set the CPU has, chosen at
//             run time (runtime/kernels_simd.cpp); tests/test_kernels_simd.cpp checks every
//             compiled target against scalar::.
// The public entry points use simd:: for the kernels where it measured faster and scalar::
// elsewhere, so both stay callable for the tests and the benchmark (tests/kernels_bench.cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "runtime/image.hpp"

namespace numacomp {

// n pixels of colour from one format to another (equal formats copy, as memmove). Source and
// destination may overlap only as the in-place packing of collectives/sparse.cpp needs: the
// destination not after the source and its pixels not wider. Otherwise they must not overlap.
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);

// Depth codes (the load's first look at a chunk of input depth) of n input depths: code[i] = z[i] <
// far ? z[i] : +infinity (NaN and depths at or beyond `far` are no fragment), and bit i % 64 of
// bits[i / 64] set where code[i] is a fragment (the words covering n are overwritten, bits past n
// clear). Returns the number of fragments.
std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n);

// Depth quantisation in bulk, in place (the DepthCodec of collectives/sparse.hpp). quantise_depths:
// each z, in the codec's range or +infinity, becomes floor((z - near) * scale + 1/2) as a float
// (the caller checked the range, so the code fits an int32); dequantise_depths: each code becomes
// near + code * scale rounded to float. +infinity stays. Double arithmetic, one rounding per
// operation, as DepthCodec::encode and decode of one value.
void quantise_depths(float* z, std::int64_t n, double near, double scale);
void dequantise_depths(float* code, std::int64_t n, double near, double scale);

// Colour codes (over mode's first look at a chunk of input colour, n pixels of format f): bit i %
// 64 of bits[i / 64] set where pixel i is active, that is has a channel other than +0 and -0 (the
// words covering n are overwritten, bits past n clear); `negative_zero` set when some channel is
// exactly -0 (which the load stores as +0), `nonfinite` when some channel is NaN or infinite (float
// formats; both left alone otherwise). Returns the number of active pixels.
struct ColourScan {
  bool negative_zero = false;
  bool nonfinite = false;
};
std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan);

// rgba32f over of n pixels, one side a rank's own input pixels `own` (the front when own_front),
// the other `other`, into out (which may be other, not own), the same bits as blend_over; own is
// looked at as colour_codes looks at it (negative_zero, nonfinite), and the number of its active
// pixels is returned. A load can leave its own pixels to the blend that reads them this way.
std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan);

namespace scalar {

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n);
void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n);
void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n);
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);
std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan);

// n channels each way. unorm8_to_floats: no overlap. floats_to_unorm8: dst may start at or before
// src (in bytes), as the in-place packing needs.
void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n);
void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n);
// floats_to_unorm8, returning whether some source bit pattern, sign cleared, is at least `limit`
// (0 < limit, as any_abs_at_least below): the conversion's one read of the source also checks it.
bool floats_to_unorm8_checked(const float* src, std::uint8_t* dst, std::size_t n,
                              std::uint32_t limit);
// depth_codes and colour_codes above, with the same contracts.
std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n);
std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan);
void quantise_depths(float* z, std::int64_t n, double near, double scale);
void dequantise_depths(float* code, std::int64_t n, double near, double scale);

}  // namespace scalar

namespace simd {

// The same contracts as scalar::. rgba16f over is vectorised where the CPU converts halves
// natively (F16C) and steps with NaN inputs run the scalar kernel (whose NaN payloads the hardware
// conversions would change); elsewhere it is the scalar code.
void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n);
void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n);
void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n);
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);
std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan);
void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n);
void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n);
bool floats_to_unorm8_checked(const float* src, std::uint8_t* dst, std::size_t n,
                              std::uint32_t limit);
// n half channels to unorm8 (what converting them to float and that to unorm8 gives), returning
// whether some half, sign cleared, is at least `limit` (0 < limit <= 0x7fff): the conversion's one
// read also finds NaN and infinity (limit 0x7c00). dst may start at or before src, in bytes.
bool halves_to_unorm8_checked(const std::uint16_t* src, std::uint8_t* dst, std::size_t n,
                              std::uint16_t limit);
// depth_codes and colour_codes above, with the same contracts.
std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n);
std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan);
void quantise_depths(float* z, std::int64_t n, double near, double scale);
void dequantise_depths(float* code, std::int64_t n, double near, double scale);

// Whether any of n float (half) bit patterns, sign cleared, is at least `limit` (0 < limit <=
// 0x7fffffff, 0x7fff): the non-finite and overflow scans of runtime/sanitize.cpp.
bool any_abs_at_least(const std::uint32_t* words, std::size_t n, std::uint32_t limit);
bool any_abs_at_least(const std::uint16_t* words, std::size_t n, std::uint16_t limit);

// The instruction set the dispatch chose (Highway's name of it, e.g. "AVX2").
std::string target_name();

}  // namespace simd

namespace kernels_detail {

// rgba16f over in chunks: both inputs widened in bulk (F16C where the CPU has it), blended in
// float by over32 (n pixels of rgba32f, out may be either input), narrowed in bulk.
using Over32 = void (*)(const float* front, const float* back, float* out, std::int64_t n);
void over_rgba16f(const void* front, const void* back, void* out, std::int64_t n, Over32 over32);

// Conversions between formats in chunks through float, with the unorm8 steps given.
using ToFloats = void (*)(const std::uint8_t* src, float* dst, std::size_t n);
using ToUnorm8 = void (*)(const float* src, std::uint8_t* dst, std::size_t n);
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n,
                    ToFloats to_floats, ToUnorm8 to_unorm8);

// colour_codes' rule for one pixel of format f: whether it is active, noting -0 and non-finite
// channels in `scan`.
inline bool colour_active(ColorFormat f, const std::byte* px, ColourScan& scan) {
  const std::size_t size = f == ColorFormat::rgba8 ? 1 : f == ColorFormat::rgba16f ? 2 : 4;
  const std::uint32_t sign = f == ColorFormat::rgba8 ? 0 : 1u << (8 * size - 1);
  const std::uint32_t inf = f == ColorFormat::rgba16f   ? 0x7c00u
                            : f == ColorFormat::rgba32f ? 0x7f800000u
                                                        : 0u;
  bool active = false;
  for (std::size_t c = 0; c < 4; ++c) {
    std::uint32_t v = 0;
    std::memcpy(&v, px + c * size, size);  // little-endian: the channel's low bytes
    const std::uint32_t mag = sign ? v & (sign - 1) : v;
    active = active || mag != 0;
    if (sign && v == sign) scan.negative_zero = true;
    if (inf && mag >= inf) scan.nonfinite = true;
  }
  return active;
}

}  // namespace kernels_detail

}  // namespace numacomp
