// Device (CUDA) counterparts of the compositing operators in runtime/operators.hpp, plus the colour
// conversions the device engine needs. Host-callable launchers over device pointers; a pointer may
// point into a peer's CUDA-IPC-mapped memory, so a kernel reads a peer's piece and blends it in
// one pass (P2P read-and-blend).
//
// Bit-exactness with the CPU operators. rgba8 is integer arithmetic (div255_round, saturation),
// identical by construction. rgba32f evaluates f + (1 - f.a) * b with __fsub_rn/__fmul_rn/__fadd_rn
// (no FMA contraction; the library's CUDA sources are also built with -fmad=false -ftz=false, and
// the host side with -ffp-contract=off, so both round the same three operations the same way,
// denormals included). rgba16f widens exactly, blends as float and rounds to nearest even once
// (__float2half_rn, which matches Imath's float-to-half for every non-NaN value; NaN inputs get
// Imath's NaN encoding too). The depth test is a comparison and a select. The only inputs on which
// CPU and GPU can differ are NaN results of rgba32f/rgba16f arithmetic (inf or NaN colour), whose
// payload bits are platform-defined; both are NaN.
//
// All launchers are asynchronous on `stream`; a launch error throws numacomp::Error. n == 0 is a
// no-op. Outputs may alias inputs (each thread reads pixel i of every input before writing it).
// Pointers with less than the natural vector alignment (4, 8, 16 bytes per pixel) are handled by a
// slower element-wise path.
#pragma once

#include <cuda_runtime_api.h>

#include <cstdint>

#include "collectives/plan.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp {

// out[i] = over(front[i], back[i]), as blend_over.
void cuda_blend_over(ColorFormat fmt, const void* front, const void* back, void* out,
                     std::int64_t n, cudaStream_t stream);

// Depth test, as blend_z: the front fragment wins when zf <= zb. Depth must be NaN-free.
void cuda_blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
                  void* cout, float* zout, std::int64_t n, cudaStream_t stream);

// One fused pass of a compositing round over an accumulator (acc_depth in z and depth mode):
//   for j in 0..nfront-1: acc = front[j] OP acc   (front[0] is the member nearest to acc)
//   for j in 0..nback-1:  acc = acc OP back[j]    (back[0] is the member nearest to acc)
// with OP = over, the depth test, or in depth mode blend_depth on depth alone (colour pointers
// are then ignored and may be null), rounding acc to `fmt` after every step. This is exactly the
// sequence of pairwise blend_over/blend_z calls the CPU engine makes, so the result is identical,
// but acc is read and written once instead of once per source. In z mode a source's colour is
// read only where its depth wins.
struct BlendSource {
  const void* color = nullptr;
  const float* depth = nullptr;  // z and depth mode
  // The flags of the TileMask (runtime/image.hpp) of the image the source lies in, or null when
  // every tile may hold fragments; read only by a blend given a TileSpan.
  const std::uint8_t* tiles = nullptr;
};
// Where a blend's n pixels lie among the tiles: pixel i of the range is pixel offset + i of an
// image `width` pixels wide, whose accumulator has the TileMask flags `acc`.
struct TileSpan {
  std::uint8_t* acc = nullptr;
  std::int64_t offset = 0, width = 0;
};
// With `tiles`, a source whose tile is flagged 0 is taken as empty there (as its pixels are) and
// not read, a pixel where every source is so is neither read nor written, and the accumulator's
// tile is flagged 1 wherever a source's is not 0 (flags only rise: 0 stays true of a tile none of
// whose pixels a source may have made non-empty). The result is the blend without tiles, bit for
// bit, when every tile flagged 0 holds empty pixels only (z mode: depth +infinity, colour 0;
// over mode: colour 0).
void cuda_blend_sources(ColorFormat fmt, Mode mode, const BlendSource* front, int nfront,
                        const BlendSource* back, int nback, void* acc_color, float* acc_depth,
                        std::int64_t n, cudaStream_t stream, const TileSpan* tiles = nullptr);

// Copies n pixels (colour of bpp bytes each, depth; either may be null on both sides) from src to
// dst, where pixel i is pixel offset + i of an image `width` pixels wide with the TileMask flags
// `tiles`: pixels of tiles flagged 0 are written empty (colour 0, depth +infinity), not read.
void cuda_copy_tiles(const void* src_color, const float* src_depth, std::size_t bpp,
                     const std::uint8_t* tiles, std::int64_t offset, std::int64_t width,
                     void* dst_color, float* dst_depth, std::int64_t n, cudaStream_t stream);

// The whole plan in one pass, for ranks that share one device: at every pixel, reads each rank's
// pixel where it lies (sources[r], by actual rank, in format fmt), canonicalised on the way as the
// load leaves it (NaN depth is +infinity, z mode's colour is empty where there is no fragment, over
// mode has no -0 channel), runs the segment's blends of `program` (collectives/plan.hpp) and
// writes the result to out_color (format fmt; not in depth mode) and, where given, out_depth
// (+infinity in over mode). Byte for byte what the plan's fold and rounds give. In z and depth mode
// the blends reduce to a scan in visibility order (PlanProgram::order) and only the winner's
// colour is read. At most kMaxPassRanks ranks.
// The output may alias one source (each thread reads every source's pixel i before writing it).
// With `tiles` (per rank a TileMask's flags, runtime/image.hpp, or null for a rank whose every
// tile may hold fragments; the image is n / width rows of `width`), the pass runs a tile at a
// time and a rank whose tile is flagged empty is taken as empty there and not read.
inline constexpr int kMaxPassRanks = 16;
void cuda_plan_pass(ColorFormat fmt, Mode mode, const PlanProgram& program,
                    const BlendSource* sources, void* out_color, float* out_depth, std::int64_t n,
                    cudaStream_t stream, const std::uint8_t* const* tiles = nullptr,
                    std::int64_t width = 0);

// The TileMask (runtime/image.hpp) of a width x height image: flags (device memory, one byte per
// tile) set to 1 for every tile holding a fragment, in z and depth mode a depth that is neither
// NaN nor +infinity (or, in z mode, a NaN or infinite colour channel, which the pass's check of
// the tiles then finds), in over mode a colour channel other than +0 and -0, and 0 for the others.
// With copy_color / copy_depth (null: none), the pixels are copied there as they are in the same
// pass (colour in fmt; no colour in depth mode, where `color` may be null).
void cuda_find_tiles(ColorFormat fmt, Mode mode, const void* color, const float* depth,
                     std::int64_t width, std::int64_t height, std::uint8_t* tiles, void* copy_color,
                     float* copy_depth, cudaStream_t stream);

// Every pixel of a tile flagged empty in `tiles` becomes empty in place (colour 0, depth
// +infinity; either plane may be null), so that pixels read whole afterwards agree with the mask.
void cuda_clear_empty_tiles(ColorFormat fmt, void* color, float* depth, std::int64_t width,
                            std::int64_t height, const std::uint8_t* tiles, cudaStream_t stream);

// Colour conversion with the rules of numacomp::convert: to float as v/255 (rgba8) or exact
// widening (half); to rgba8 by clamping to [0,1] and floor(v * 255 + 0.5); to half by rounding to
// nearest even. Same formats: a copy. src and dst must not overlap unless they are equal and the
// formats are the same.
void cuda_convert_color(ColorFormat from, const void* src, ColorFormat to, void* dst,
                        std::int64_t n, cudaStream_t stream);

// dst[i] = isnan(src[i]) ? +infinity : src[i]  (the engine's depth input rule). May alias. With
// `clear_color` (n pixels of format fmt), the colour of every pixel whose depth is then +infinity
// (no fragment) becomes 0 in the same pass, as the CPU load stores z mode's empty pixels.
void cuda_copy_depth(const float* src, float* dst, std::int64_t n, cudaStream_t stream,
                     void* clear_color = nullptr, ColorFormat fmt = ColorFormat::rgba8);

// *count = the pixels among n of `color` (device memory) with a NaN or infinite channel; rgba8
// has none. With `tiles` (a TileMask's flags of an image `width` pixels wide), only the pixels of
// tiles not flagged empty count. Asynchronous: read *count after the stream is synchronised.
void cuda_count_nonfinite(ColorFormat fmt, const void* color, std::int64_t n, int* count,
                          cudaStream_t stream, const std::uint8_t* tiles = nullptr,
                          std::int64_t width = 0);

// Every -0 channel of n pixels of a float format becomes +0, in place, as the CPU load stores over
// mode's pixels (rgba8: nothing to do).
void cuda_clear_negative_zeros(ColorFormat fmt, void* color, std::int64_t n, cudaStream_t stream);

// dst[i] = value.
void cuda_fill_depth(float* dst, float value, std::int64_t n, cudaStream_t stream);

}  // namespace numacomp
