#include "collectives/cuda/bench_kernels.hpp"

#include <algorithm>
#include <cmath>

#include "runtime/cuda_check.hpp"

namespace numacomp {

namespace {

// A 32-bit integer hash (lowbias32): good enough to make independent-looking pixels.
__host__ __device__ __forceinline__ std::uint32_t mix(std::uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

__device__ __forceinline__ float unit(std::uint32_t h) {  // [0, 1)
  return static_cast<float>(h >> 8) * (1.0f / 16777216.0f);
}

__global__ void synthetic_kernel(float4* color, float* depth, std::int64_t n, std::uint32_t seed,
                                 std::uint32_t active24) {
  const std::int64_t stride = static_cast<std::int64_t>(gridDim.x) * blockDim.x;
  for (std::int64_t i = static_cast<std::int64_t>(blockIdx.x) * blockDim.x + threadIdx.x; i < n;
       i += stride) {
    const std::uint32_t h0 =
        mix(static_cast<std::uint32_t>(i) ^ mix(seed ^ static_cast<std::uint32_t>(i >> 32)));
    if ((h0 & 0xffffffu) >= active24) {
      color[i] = make_float4(0, 0, 0, 0);
      if (depth) depth[i] = __int_as_float(0x7f800000);
      continue;
    }
    const std::uint32_t h1 = mix(h0 + 1), h2 = mix(h0 + 2), h3 = mix(h0 + 3), h4 = mix(h0 + 4);
    const float a = unit(h1);
    color[i] = make_float4(a * unit(h2), a * unit(h3), a * unit(h4), a);
    if (depth) depth[i] = unit(mix(h0 + 5));
  }
}

struct Rects {
  std::int64_t x0[4], y0[4], w, h;
};

__global__ void synthetic_rects_kernel(float4* color, float* depth, std::int64_t width,
                                       std::int64_t n, std::uint32_t seed, Rects r) {
  const std::int64_t stride = static_cast<std::int64_t>(gridDim.x) * blockDim.x;
  for (std::int64_t i = static_cast<std::int64_t>(blockIdx.x) * blockDim.x + threadIdx.x; i < n;
       i += stride) {
    const std::int64_t x = i % width, y = i / width;
    bool in = false;
    for (int q = 0; q < 4; ++q)
      in = in || (x >= r.x0[q] && x < r.x0[q] + r.w && y >= r.y0[q] && y < r.y0[q] + r.h);
    if (!in) {
      color[i] = make_float4(0, 0, 0, 0);
      if (depth) depth[i] = __int_as_float(0x7f800000);
      continue;
    }
    const std::uint32_t h0 =
        mix(static_cast<std::uint32_t>(i) ^ mix(seed ^ static_cast<std::uint32_t>(i >> 32)));
    const std::uint32_t h1 = mix(h0 + 1), h2 = mix(h0 + 2), h3 = mix(h0 + 3), h4 = mix(h0 + 4);
    const float a = unit(h1);
    color[i] = make_float4(a * unit(h2), a * unit(h3), a * unit(h4), a);
    if (depth) depth[i] = unit(mix(h0 + 5));
  }
}

}  // namespace

void cuda_synthetic_rects(float* color, float* depth, std::int64_t width, std::int64_t height,
                          std::uint32_t seed, double active, cudaStream_t stream) {
  const std::int64_t n = width * height;
  if (n <= 0) return;
  const double side = std::sqrt(std::clamp(active, 0.0, 1.0) / 4.0);
  Rects r{};
  r.w = static_cast<std::int64_t>(std::llround(side * static_cast<double>(width)));
  r.h = static_cast<std::int64_t>(std::llround(side * static_cast<double>(height)));
  for (int q = 0; q < 4; ++q) {
    const double ux = (mix(seed ^ (0x7ec7u + 2u * q)) >> 8) * (1.0 / 16777216.0);
    const double uy = (mix(seed ^ (0x7ec7u + 2u * q + 1u)) >> 8) * (1.0 / 16777216.0);
    r.x0[q] = static_cast<std::int64_t>(ux * static_cast<double>(width - r.w));
    r.y0[q] = static_cast<std::int64_t>(uy * static_cast<double>(height - r.h));
  }
  const unsigned grid = static_cast<unsigned>(std::min<std::int64_t>((n + 255) / 256, 1 << 20));
  synthetic_rects_kernel<<<grid, 256, 0, stream>>>(reinterpret_cast<float4*>(color), depth, width,
                                                   n, seed, r);
  NUMACOMP_CUDA_CHECK(cudaGetLastError());
}

void cuda_synthetic_image(float* color, float* depth, std::int64_t n, std::uint32_t seed,
                          double active, cudaStream_t stream) {
  if (n <= 0) return;
  const double a = std::clamp(active, 0.0, 1.0);
  const std::uint32_t active24 = static_cast<std::uint32_t>(a * 16777216.0);
  const unsigned grid = static_cast<unsigned>(std::min<std::int64_t>((n + 255) / 256, 1 << 20));
  synthetic_kernel<<<grid, 256, 0, stream>>>(reinterpret_cast<float4*>(color), depth, n, seed,
                                             active24);
  NUMACOMP_CUDA_CHECK(cudaGetLastError());
}

}  // namespace numacomp
