// float <-> half (IEEE binary16) conversion: one pixel at a time through Imath::half, and in bulk
// through the CPU's F16C instructions where it has them (checked once, at run time) or Imath
// elsewhere. Both give Imath's bits for every input: round to nearest, ties to even, overflow to
// infinity (Imath itself compiles to F16C when built for it), and NaNs, which F16C would quiet
// where Imath keeps a signalling payload, go through Imath. tests/test_half.cpp checks every half
// and every float bit pattern.
#pragma once

#include <cstddef>
#include <cstdint>

#include <Imath/half.h>

namespace numacomp {

inline float half_to_float(std::uint16_t bits) {
  Imath::half h;
  h.setBits(bits);
  return static_cast<float>(h);
}

inline std::uint16_t float_to_half(float v) {
  return Imath::half(v).bits();
}

// n values; the arrays must not overlap.
void halves_to_floats(const std::uint16_t* h, float* f, std::size_t n);
void floats_to_halves(const float* f, std::uint16_t* h, std::size_t n);

// True when the bulk conversions use F16C.
bool half_hardware();

}  // namespace numacomp
