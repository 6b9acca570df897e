// Synthetic partial images generated on the GPU for the device benchmark (internal header).
#pragma once

#include <cuda_runtime_api.h>

#include <cstdint>

namespace numacomp {

// Fills n pixels of rgba32f colour (and depth when depth != nullptr) with a deterministic
// pseudo-random partial image of one rank: a fraction `active` of the pixels hold a valid
// premultiplied fragment (colour <= alpha) at a depth in [0, 1), the rest are empty (zero colour,
// depth +infinity). Different seeds give independent images.
void cuda_synthetic_image(float* color_rgba32f, float* depth, std::int64_t n, std::uint32_t seed,
                          double active, cudaStream_t stream);

// The same with the fragments in four rectangles of a width x height image, each of the image's
// aspect and a quarter of `active` of its area, at places drawn from the seed (they may overlap,
// so together they cover about `active`), as a renderer's objects would lie; every pixel in them
// holds a fragment.
void cuda_synthetic_rects(float* color_rgba32f, float* depth, std::int64_t width,
                          std::int64_t height, std::uint32_t seed, double active,
                          cudaStream_t stream);

}  // namespace numacomp
