// The CUDA kernels of blend_kernels.hpp run on the host: the same kernel bodies (they are
// __host__ __device__ functions of block and thread index) called for every block and thread of the
// same launch geometry, on host pointers. For testing where there is no GPU (CI): the kernels'
// logic is then checked against the CPU operators bit for bit, and a GPU run checks the same
// bodies on the device. Slow (a loop over threads); not for production use.
#pragma once

#include <cstdint>

#include "collectives/cuda/blend_kernels.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp::cuda_emulation {

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n);
void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n);
void blend_sources(ColorFormat fmt, Mode mode, const BlendSource* front, int nfront,
                   const BlendSource* back, int nback, void* acc_color, float* acc_depth,
                   std::int64_t n, const TileSpan* tiles = nullptr);
void copy_tiles(const void* src_color, const float* src_depth, std::size_t bpp,
                const std::uint8_t* tiles, std::int64_t offset, std::int64_t width, void* dst_color,
                float* dst_depth, std::int64_t n);
void plan_pass(ColorFormat fmt, Mode mode, const PlanProgram& program, const BlendSource* sources,
               void* out_color, float* out_depth, std::int64_t n,
               const std::uint8_t* const* tiles = nullptr, std::int64_t width = 0);
void find_tiles(ColorFormat fmt, Mode mode, const void* color, const float* depth,
                std::int64_t width, std::int64_t height, std::uint8_t* tiles, void* copy_color,
                float* copy_depth);
void clear_empty_tiles(ColorFormat fmt, void* color, float* depth, std::int64_t width,
                       std::int64_t height, const std::uint8_t* tiles);
// The pixels with a NaN or infinite channel among those of tiles not flagged empty (every pixel
// without tiles), as cuda_count_nonfinite counts them with tiles.
int count_nonfinite(ColorFormat fmt, const void* color, std::int64_t width, std::int64_t height,
                    const std::uint8_t* tiles);
void convert_color(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);
void copy_depth(const float* src, float* dst, std::int64_t n, void* clear_color = nullptr,
                ColorFormat fmt = ColorFormat::rgba8);
void clear_negative_zeros(ColorFormat fmt, void* color, std::int64_t n);

}  // namespace numacomp::cuda_emulation
