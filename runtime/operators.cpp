#include "runtime/operators.hpp"

#include <algorithm>
#include <bit>
#include <cstring>

#include "runtime/error.hpp"
#include "runtime/half.hpp"
#include "runtime/kernels.hpp"
#include "runtime/names.hpp"

namespace numacomp {

NUMACOMP_ENUM_NAMES(Mode, parse_mode, "mode", "z", "over", "depth")

namespace {

template <class P>
void over_range(const void* front, const void* back, void* out, std::int64_t n) {
  const P* f = static_cast<const P*>(front);
  const P* b = static_cast<const P*>(back);
  P* o = static_cast<P*>(out);
  for (std::int64_t i = 0; i < n; ++i) o[i] = over(f[i], b[i]);
}

void over_floats(const float* front, const float* back, float* out, std::int64_t n) {
  over_range<Rgba32f>(front, back, out, n);
}

template <class P>
void z_range(const void* cf, const float* zf, const void* cb, const float* zb, void* cout,
             float* zout, std::int64_t n) {
  const P* f = static_cast<const P*>(cf);
  const P* b = static_cast<const P*>(cb);
  P* o = static_cast<P*>(cout);
  for (std::int64_t i = 0; i < n; ++i) {
    const bool front = front_wins(zf[i], zb[i]);
    o[i] = front ? f[i] : b[i];
    zout[i] = front ? zf[i] : zb[i];
  }
}

// Which range kernels use the vectorised code: those that measured faster than the scalar loop
// (tests/kernels_bench, 4M pixels out of cache). rgba8 over and the depth tests with colour do
// (the scalar loops do not vectorise); rgba32f over and depth alone do not, as the compiler
// vectorises their scalar loops already and both are bound by memory. rgba16f over widens,
// blends and narrows in vector lanes (F16C), 4.8x the chunked scalar path.
constexpr bool kSimdOver8 = true, kSimdOver32f = false, kSimdOver16f = true, kSimdZ = true,
               kSimdDepth = false;

}  // namespace

namespace kernels_detail {

// Chunk by chunk, so out may be front or back: each chunk is read whole before it is written. The
// same bits as over(Rgba16f, Rgba16f) pixel by pixel.
void over_rgba16f(const void* front, const void* back, void* out, std::int64_t n, Over32 over32) {
  constexpr std::int64_t kChunk = 256;
  const auto* f = static_cast<const std::byte*>(front);
  const auto* b = static_cast<const std::byte*>(back);
  auto* o = static_cast<std::byte*>(out);
  std::uint16_t hf[kChunk * 4], hb[kChunk * 4];
  float wf[kChunk * 4], wb[kChunk * 4];
  for (std::int64_t i = 0; i < n; i += kChunk) {
    const std::size_t m = static_cast<std::size_t>(std::min(kChunk, n - i)),
                      at = static_cast<std::size_t>(i) * sizeof(Rgba16f);
    std::memcpy(hf, f + at, m * sizeof(Rgba16f));
    std::memcpy(hb, b + at, m * sizeof(Rgba16f));
    halves_to_floats(hf, wf, 4 * m);
    halves_to_floats(hb, wb, 4 * m);
    over32(wf, wb, wf, static_cast<std::int64_t>(m));
    floats_to_halves(wf, hf, 4 * m);
    std::memcpy(o + at, hf, m * sizeof(Rgba16f));
  }
}

}  // namespace kernels_detail

Rgba16f over(Rgba16f f, Rgba16f b) {
  const Rgba32f r =
      over(Rgba32f{half_to_float(f.r), half_to_float(f.g), half_to_float(f.b), half_to_float(f.a)},
           Rgba32f{half_to_float(b.r), half_to_float(b.g), half_to_float(b.b), half_to_float(b.a)});
  return {float_to_half(r.r), float_to_half(r.g), float_to_half(r.b), float_to_half(r.a)};
}

namespace scalar {

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n) {
  switch (fmt) {
    case ColorFormat::rgba8:
      return over_range<Rgba8>(front, back, out, n);
    case ColorFormat::rgba16f:
      return kernels_detail::over_rgba16f(front, back, out, n, over_floats);
    case ColorFormat::rgba32f:
      return over_range<Rgba32f>(front, back, out, n);
  }
}

void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n) {
  switch (fmt) {
    case ColorFormat::rgba8:
      return z_range<Rgba8>(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba16f:
      return z_range<Rgba16f>(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba32f:
      return z_range<Rgba32f>(cf, zf, cb, zb, cout, zout, n);
  }
}

void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n) {
  for (std::int64_t i = 0; i < n; ++i) zout[i] = nearer_depth(zf[i], zb[i]);
}

// +infinity is kept by a select on bits and stands in for near (quantising) or 0 (dequantising)
// meanwhile, so these loops have no branch.
void quantise_depths(float* z, std::int64_t n, double near, double scale) {
  const std::uint64_t near_bits = std::bit_cast<std::uint64_t>(near);
  for (std::int64_t i = 0; i < n; ++i) {
    const std::uint32_t b = std::bit_cast<std::uint32_t>(z[i]);
    const std::uint32_t keep = b == std::bit_cast<std::uint32_t>(kEmptyDepth) ? ~0u : 0u;
    const std::uint64_t wide = std::bit_cast<std::uint64_t>(static_cast<double>(z[i]));
    const double v =
        std::bit_cast<double>((wide & ~std::uint64_t{keep}) | (near_bits & std::uint64_t{keep}));
    const double u = (v - near) * scale;
    const float code = static_cast<float>(static_cast<std::int32_t>(u + 0.5));
    z[i] = std::bit_cast<float>((std::bit_cast<std::uint32_t>(code) & ~keep) | (b & keep));
  }
}

void dequantise_depths(float* code, std::int64_t n, double near, double scale) {
  for (std::int64_t i = 0; i < n; ++i) {
    const std::uint32_t b = std::bit_cast<std::uint32_t>(code[i]);
    const std::uint32_t keep = b == std::bit_cast<std::uint32_t>(kEmptyDepth) ? ~0u : 0u;
    const float c = std::bit_cast<float>(b & ~keep);
    const float z = static_cast<float>(near + static_cast<double>(c) * scale);
    code[i] = std::bit_cast<float>((std::bit_cast<std::uint32_t>(z) & ~keep) | (b & keep));
  }
}

std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n) {
  std::int64_t count = 0;
  for (std::int64_t w = 0; w < (n + 63) / 64; ++w) bits[w] = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const bool fragment = z[i] < far;
    code[i] = fragment ? z[i] : kEmptyDepth;
    bits[i >> 6] |= static_cast<std::uint64_t>(fragment) << (i & 63);
    count += fragment;
  }
  return count;
}

std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan) {
  const auto* p = static_cast<const std::byte*>(px);
  const std::size_t bpp = bytes_per_pixel(f);
  for (std::int64_t w = 0; w < (n + 63) / 64; ++w) bits[w] = 0;
  std::int64_t count = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const bool active =
        kernels_detail::colour_active(f, p + static_cast<std::size_t>(i) * bpp, scan);
    bits[i >> 6] |= static_cast<std::uint64_t>(active) << (i & 63);
    count += active;
  }
  return count;
}

std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan) {
  std::int64_t active = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    Rgba32f po, px;
    std::memcpy(&po, own + 4 * i, sizeof po);
    std::memcpy(&px, other + 4 * i, sizeof px);
    const Rgba32f r = own_front ? over(po, px) : over(px, po);
    std::memcpy(out + 4 * i, &r, sizeof r);
    active += kernels_detail::colour_active(ColorFormat::rgba32f,
                                            reinterpret_cast<const std::byte*>(own + 4 * i), scan);
  }
  return active;
}

}  // namespace scalar

std::int64_t over_own_rgba32f(const float* own, const float* other, float* out, std::int64_t n,
                              bool own_front, ColourScan& scan) {
  return simd::over_own_rgba32f(own, other, out, n, own_front, scan);
}

std::int64_t colour_codes(ColorFormat f, const void* px, std::uint64_t* bits, std::int64_t n,
                          ColourScan& scan) {
  return simd::colour_codes(f, px, bits, n, scan);
}

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n) {
  const bool vec = fmt == ColorFormat::rgba8     ? kSimdOver8
                   : fmt == ColorFormat::rgba32f ? kSimdOver32f
                                                 : kSimdOver16f;
  vec ? simd::blend_over(fmt, front, back, out, n) : scalar::blend_over(fmt, front, back, out, n);
}

void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n) {
  kSimdZ ? simd::blend_z(fmt, cf, zf, cb, zb, cout, zout, n)
         : scalar::blend_z(fmt, cf, zf, cb, zb, cout, zout, n);
}

std::int64_t depth_codes(const float* z, float far, float* code, std::uint64_t* bits,
                         std::int64_t n) {
  return simd::depth_codes(z, far, code, bits, n);
}

void quantise_depths(float* z, std::int64_t n, double near, double scale) {
  simd::quantise_depths(z, n, near, scale);
}

void dequantise_depths(float* code, std::int64_t n, double near, double scale) {
  simd::dequantise_depths(code, n, near, scale);
}

void blend_depth(const float* zf, const float* zb, float* zout, std::int64_t n) {
  kSimdDepth ? simd::blend_depth(zf, zb, zout, n) : scalar::blend_depth(zf, zb, zout, n);
}

}  // namespace numacomp
