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

namespace scalar {

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n);
void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n);
void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n);
void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);

// n channels each way. unorm8_to_floats: no overlap. floats_to_unorm8: dst may start at or before
// src (in bytes), as the in-place packing needs.
void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n);
void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n);
// depth_codes above, with the same contract.
std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n);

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
void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n);
void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n);
// depth_codes above, with the same contract.
std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n);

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

}  // namespace kernels_detail

}  // namespace numacomp
