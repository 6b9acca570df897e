// The demo's renderer on the GPU (`numacomp render --device gpu`): a CUDA kernel draws a rank's
// part of the scene straight into device memory, typically the GPU Compositor's lent framebuffer,
// so compositing starts without a host copy or an upload of the partial image. The shading is
// apps/scene_pixels.hpp's, the same code the CPU renderer runs. Needs no CUDA headers; only
// built with CUDA (NUMACOMP_HAVE_CUDA).
#pragma once

#include <vector>

#include "apps/scene.hpp"
#include "apps/scene_pixels.hpp"
#include "runtime/image.hpp"

namespace numacomp::apps {

class GpuRenderer {
 public:
  // Copies the scene's objects to the current device once. Throws Error on a bad rank or order
  // (as render_part) and on CUDA errors.
  GpuRenderer(const Scene& scene, int rank, int ranks, const std::vector<int>& order);
  ~GpuRenderer();
  GpuRenderer(const GpuRenderer&) = delete;
  GpuRenderer& operator=(const GpuRenderer&) = delete;

  // Draws every pixel of this rank's part into `target` (device memory of the current device,
  // any colour format, a depth plane in z mode): render_part's image converted to the target's
  // format, up to the last bits of exp and pow (apps/scene_pixels.hpp). Empty pixels are colour
  // 0 and depth +infinity. With `tiles` (device memory, the target's TileMask: the GPU
  // Compositor's framebuffer_tiles()), each tile's flag is written too, 1 where a pixel of the
  // tile was hit and 0 elsewhere, as the pixels are drawn. Returns when the drawing is done.
  void draw(const ImageView& target, const TileMask* tiles = nullptr) const;

 private:
  Mode mode_;
  SceneData data_;  // arrays in device memory
  Sphere* spheres_ = nullptr;
  Blob* blobs_ = nullptr;
};

}  // namespace numacomp::apps
