#include "apps/render_gpu.hpp"

#include <cuda_fp16.h>

#include <cstdint>
#include <string>

#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"

namespace numacomp::apps {

namespace {

// Colour stores with the rules of numacomp::convert from rgba32f: bytes as to_unorm8, halves
// rounded to nearest even (as Imath's float-to-half for the finite values a render gives).
template <ColorFormat F>
__device__ void store(void* color, std::int64_t i, const Fragment& f) {
  if constexpr (F == ColorFormat::rgba32f) {
    static_cast<float4*>(color)[i] = make_float4(f.r, f.g, f.b, f.a);
  } else if constexpr (F == ColorFormat::rgba16f) {
    __half* h = static_cast<__half*>(color) + 4 * i;
    h[0] = __float2half_rn(f.r);
    h[1] = __float2half_rn(f.g);
    h[2] = __float2half_rn(f.b);
    h[3] = __float2half_rn(f.a);
  } else {
    uchar4 b;
    b.x = to_unorm8(f.r);
    b.y = to_unorm8(f.g);
    b.z = to_unorm8(f.b);
    b.w = to_unorm8(f.a);
    static_cast<uchar4*>(color)[i] = b;
  }
}

// Draws pixel (x, y): its fragment, or an empty pixel (colour 0, depth +infinity) where none hits.
// Returns whether one hit.
template <ColorFormat F>
__device__ bool draw_pixel(const SceneData& s, const Camera& cam, bool spheres, void* color,
                           float* depth, std::int64_t x, std::int64_t y) {
  const std::int64_t i = y * cam.width + x;
  const Fragment f = spheres ? sphere_fragment(s, cam, x, y) : slab_fragment(s, cam, x, y);
  store<F>(color, i, f.hit ? f : Fragment{});
  if (depth) depth[i] = f.hit ? f.depth : INFINITY;
  return f.hit;
}

template <ColorFormat F>
__global__ void draw_kernel(SceneData s, Camera cam, bool spheres, void* color, float* depth) {
  const std::int64_t n = cam.width * cam.height;
  const std::int64_t stride = static_cast<std::int64_t>(gridDim.x) * blockDim.x;
  for (std::int64_t i = static_cast<std::int64_t>(blockIdx.x) * blockDim.x + threadIdx.x; i < n;
       i += stride)
    draw_pixel<F>(s, cam, spheres, color, depth, i % cam.width, i / cam.width);
}

// The same a tile of TileMask::kSide x kSide pixels a block (kSide * kSide / blockDim.x rows of
// it a thread), flagging the tile from its pixels: 1 if any was hit.
template <ColorFormat F>
__global__ void draw_tiles_kernel(SceneData s, Camera cam, bool spheres, void* color, float* depth,
                                  TileMask tiles) {
  constexpr std::int64_t side = TileMask::kSide;
  const std::int64_t rows = blockDim.x / side;
  for (std::int64_t t = blockIdx.x; t < tiles.tiles_x * tiles.tiles_y; t += gridDim.x) {
    const std::int64_t x = (t % tiles.tiles_x) * side + threadIdx.x % side;
    const std::int64_t top = (t / tiles.tiles_x) * side;
    int hit = 0;
    // Every thread reaches the barrier below, also those whose column is past the image's edge.
    for (std::int64_t y = top + threadIdx.x / side;
         x < cam.width && y < cam.height && y < top + side; y += rows)
      hit |= draw_pixel<F>(s, cam, spheres, color, depth, x, y) ? 1 : 0;
    hit = __syncthreads_or(hit);
    if (threadIdx.x == 0) tiles.flags[t] = hit ? 1 : 0;
  }
}

template <class T>
T* to_device(const std::vector<T>& v) {
  if (v.empty()) return nullptr;
  void* p = nullptr;
  NUMACOMP_CUDA_CHECK(cudaMalloc(&p, v.size() * sizeof(T)));
  const cudaError_t e = cudaMemcpy(p, v.data(), v.size() * sizeof(T), cudaMemcpyHostToDevice);
  if (e != cudaSuccess) {
    cudaFree(p);
    NUMACOMP_CUDA_CHECK(e);
  }
  return static_cast<T*>(p);
}

}  // namespace

GpuRenderer::GpuRenderer(const Scene& scene, int rank, int ranks, const std::vector<int>& order)
    : mode_(scene.mode), data_(scene_data(scene, rank, ranks, order)) {
  spheres_ = to_device(scene.spheres);
  try {
    blobs_ = to_device(scene.blobs);
  } catch (...) {
    cudaFree(spheres_);
    throw;
  }
  data_.spheres = spheres_;
  data_.blobs = blobs_;
}

GpuRenderer::~GpuRenderer() {
  cudaFree(spheres_);
  cudaFree(blobs_);
}

void GpuRenderer::draw(const ImageView& target, const TileMask* tiles) const {
  const ImageDesc& d = target.desc();
  const bool spheres = mode_ == Mode::z;
  if (!target.color() || (spheres && !target.depth()))
    throw Error("the GPU renderer draws colour" + std::string(spheres ? " and depth" : "") +
                ", but the target image " + d.to_string() + " has no plane for it");
  if (d.pixels() == 0) return;
  const Camera cam = make_camera(d.width, d.height);
  constexpr int kThreads = 256;
  const std::int64_t blocks = std::min<std::int64_t>((d.pixels() + kThreads - 1) / kThreads, 65535);
  const auto grid = static_cast<unsigned>(blocks);
  float* depth = spheres ? target.depth() : nullptr;
  if (tiles) {
    if (tiles->tiles_x != TileMask::across(d.width) || tiles->tiles_y != TileMask::across(d.height))
      throw Error("the GPU renderer's tile flags do not match the target image " + d.to_string());
    const auto tgrid = static_cast<unsigned>(std::min<std::int64_t>(tiles->count(), 65535));
    switch (d.color) {
      case ColorFormat::rgba8:
        draw_tiles_kernel<ColorFormat::rgba8>
            <<<tgrid, kThreads>>>(data_, cam, spheres, target.color(), depth, *tiles);
        break;
      case ColorFormat::rgba16f:
        draw_tiles_kernel<ColorFormat::rgba16f>
            <<<tgrid, kThreads>>>(data_, cam, spheres, target.color(), depth, *tiles);
        break;
      case ColorFormat::rgba32f:
        draw_tiles_kernel<ColorFormat::rgba32f>
            <<<tgrid, kThreads>>>(data_, cam, spheres, target.color(), depth, *tiles);
        break;
    }
    NUMACOMP_CUDA_CHECK(cudaGetLastError());
    NUMACOMP_CUDA_CHECK(cudaDeviceSynchronize());
    return;
  }
  switch (d.color) {
    case ColorFormat::rgba8:
      draw_kernel<ColorFormat::rgba8>
          <<<grid, kThreads>>>(data_, cam, spheres, target.color(), depth);
      break;
    case ColorFormat::rgba16f:
      draw_kernel<ColorFormat::rgba16f>
          <<<grid, kThreads>>>(data_, cam, spheres, target.color(), depth);
      break;
    case ColorFormat::rgba32f:
      draw_kernel<ColorFormat::rgba32f>
          <<<grid, kThreads>>>(data_, cam, spheres, target.color(), depth);
      break;
  }
  NUMACOMP_CUDA_CHECK(cudaGetLastError());
  NUMACOMP_CUDA_CHECK(cudaDeviceSynchronize());
}

}  // namespace numacomp::apps
