// Compositing operators on premultiplied RGBA (Porter and Duff's `over`) and the depth test.
// Header-only so the engine's hot loops inline them; the range kernels live in operators.cpp.
#pragma once

#include <cstdint>

#include "runtime/image.hpp"
#include "runtime/pixel_rules.hpp"

namespace numacomp {

enum class Mode : std::uint8_t {
  z,      // depth test: nearer wins; on equal depth the fragment earlier in visibility order wins
  over,   // premultiplied over, front to back in visibility order
  depth,  // depth only: the nearest depth wins, no colour travels or is blended (docs/SPARSE.md)
};
std::string_view to_string(Mode m);
Mode parse_mode(std::string_view s);

// The per-pixel rules (div255_round, over8, over for rgba8 and rgba32f, the depth test) are in
// runtime/pixel_rules.hpp, shared with the CUDA kernels.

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
