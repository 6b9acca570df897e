#include "runtime/image.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "runtime/error.hpp"
#include "runtime/half.hpp"
#include "runtime/kernels.hpp"
#include "runtime/names.hpp"
#include "runtime/pixel_rules.hpp"

namespace numacomp {

std::size_t bytes_per_pixel(ColorFormat f) {
  switch (f) {
    case ColorFormat::rgba8:
      return sizeof(Rgba8);
    case ColorFormat::rgba16f:
      return sizeof(Rgba16f);
    case ColorFormat::rgba32f:
      return sizeof(Rgba32f);
  }
  throw Error("invalid colour format");
}

NUMACOMP_ENUM_NAMES(ColorFormat, parse_color_format, "colour format", "rgba8", "rgba16f", "rgba32f")

std::string ImageDesc::to_string() const {
  return std::to_string(width) + "x" + std::to_string(height) + " " +
         std::string(numacomp::to_string(color)) + (depth ? "+depth" : "");
}

Image::Image(const ImageDesc& desc) : desc_(desc) {
  if (desc.width < 0 || desc.height < 0)
    throw Error("image size must not be negative: " + desc.to_string());
  color_.resize(desc.color_bytes());
  if (desc.depth) depth_.resize(static_cast<std::size_t>(desc.pixels()));
  clear();
}

void Image::clear() {
  std::fill(color_.begin(), color_.end(), std::byte{0});  // all-zero bits are 0 in every format
  std::fill(depth_.begin(), depth_.end(), kEmptyDepth);
}

Rgba32f load_pixel(const ConstImageView& v, std::int64_t i) {
  switch (v.desc().color) {
    case ColorFormat::rgba8: {
      const Rgba8 p = v.pixels<Rgba8>()[i];
      return {from_unorm8(p.r), from_unorm8(p.g), from_unorm8(p.b), from_unorm8(p.a)};
    }
    case ColorFormat::rgba16f: {
      const Rgba16f p = v.pixels<Rgba16f>()[i];
      return {half_to_float(p.r), half_to_float(p.g), half_to_float(p.b), half_to_float(p.a)};
    }
    case ColorFormat::rgba32f:
      return v.pixels<Rgba32f>()[i];
  }
  return {};
}

namespace {

void store_pixel(const ImageView& v, std::int64_t i, Rgba32f c) {
  switch (v.desc().color) {
    case ColorFormat::rgba8:
      v.pixels<Rgba8>()[i] = {to_unorm8(c.r), to_unorm8(c.g), to_unorm8(c.b), to_unorm8(c.a)};
      return;
    case ColorFormat::rgba16f:
      v.pixels<Rgba16f>()[i] = {float_to_half(c.r), float_to_half(c.g), float_to_half(c.b),
                                float_to_half(c.a)};
      return;
    case ColorFormat::rgba32f:
      v.pixels<Rgba32f>()[i] = c;
      return;
  }
}

}  // namespace

Rgba32f Image::get(std::int64_t i) const {
  return load_pixel(view(), i);
}
void Image::set(std::int64_t i, Rgba32f c) {
  store_pixel(view(), i, c);
}

void convert(const ConstImageView& src, const ImageView& dst, std::int64_t begin,
             std::int64_t end) {
  const ImageDesc& s = src.desc();
  const ImageDesc& d = dst.desc();
  if (s.width != d.width || s.height != d.height)
    throw Error("convert: size mismatch " + s.to_string() + " vs " + d.to_string());
  if (begin < 0 || end > s.pixels() || begin > end) throw Error("convert: range out of bounds");
  const std::size_t n = static_cast<std::size_t>(end - begin);
  const std::size_t sb = bytes_per_pixel(s.color), db = bytes_per_pixel(d.color);
  convert_pixels(s.color, src.color() + begin * sb, d.color, dst.color() + begin * db, end - begin);
  if (d.depth) {
    if (s.depth)
      std::copy_n(src.depth() + begin, n, dst.depth() + begin);
    else
      std::fill_n(dst.depth() + begin, n, kEmptyDepth);
  }
}

// --- colour conversion of ranges --------------------------------------------------------------

namespace {

// from_unorm8(v) for every v, computed once by the same division: a lookup is exact and four
// divisions per pixel are not cheap.
struct Unorm8Table {
  float v[256];
  Unorm8Table() {
    for (std::uint32_t i = 0; i < 256; ++i) v[i] = from_unorm8(i);
  }
};
const Unorm8Table kUnorm8;

// Whether the rgba8 <-> rgba32f conversions use the vectorised code (they measured faster than the
// scalar loops, tests/kernels_bench.cpp).
constexpr bool kSimdConvert = true;

}  // namespace

namespace scalar {

// dst need not be aligned for float (convert_pixels takes any byte position): stored bytewise.
void unorm8_to_floats(const std::uint8_t* src, float* dst, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) std::memcpy(dst + i, &kUnorm8.v[src[i]], sizeof(float));
}

// Forward, one channel read before it is written: a destination at or before the source never
// overwrites a source channel not yet read.
void floats_to_unorm8(const float* src, std::uint8_t* dst, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    float v;
    std::memcpy(&v, src + i, sizeof v);
    const std::uint8_t u = to_unorm8(v);
    std::memcpy(dst + i, &u, 1);
  }
}

bool floats_to_unorm8_checked(const float* src, std::uint8_t* dst, std::size_t n,
                              std::uint32_t limit) {
  bool any = false;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t bits;
    std::memcpy(&bits, src + i, sizeof bits);
    any |= (bits & 0x7fffffffu) >= limit;
    const std::uint8_t u = to_unorm8(std::bit_cast<float>(bits));
    std::memcpy(dst + i, &u, 1);
  }
  return any;
}

void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n) {
  kernels_detail::convert_pixels(from, src, to, dst, n, unorm8_to_floats, floats_to_unorm8);
}

}  // namespace scalar

namespace kernels_detail {

void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n,
                    ToFloats to_floats, ToUnorm8 to_unorm8) {
  if (n <= 0) return;
  const auto* s = static_cast<const std::byte*>(src);
  auto* d = static_cast<std::byte*>(dst);
  const std::size_t channels = 4 * static_cast<std::size_t>(n);
  if (from == to) {
    std::memmove(d, s, static_cast<std::size_t>(n) * bytes_per_pixel(from));
    return;
  }
  // rgba8 <-> rgba32f directly. rgba32f -> rgba8 may be in place (destination not after the
  // source): the unorm8 step allows that. rgba8 -> rgba32f widens, so cannot overlap.
  if (from == ColorFormat::rgba8 && to == ColorFormat::rgba32f)
    return to_floats(reinterpret_cast<const std::uint8_t*>(s), reinterpret_cast<float*>(d),
                     channels);
  if (from == ColorFormat::rgba32f && to == ColorFormat::rgba8)
    return to_unorm8(reinterpret_cast<const float*>(s), reinterpret_cast<std::uint8_t*>(d),
                     channels);
  // rgba32f <-> rgba16f directly, when the channels are aligned as their type (the bulk
  // converters read and write them as floats and halves). Narrowing in place is safe: each block of
  // halves is written below the floats still to be read, as for rgba8 above.
  const auto aligned = [](const void* p, std::size_t a) {
    return reinterpret_cast<std::uintptr_t>(p) % a == 0;
  };
  if (from == ColorFormat::rgba32f && to == ColorFormat::rgba16f && aligned(s, 4) && aligned(d, 2))
    return floats_to_halves(reinterpret_cast<const float*>(s), reinterpret_cast<std::uint16_t*>(d),
                            channels);
  if (from == ColorFormat::rgba16f && to == ColorFormat::rgba32f && aligned(s, 2) && aligned(d, 4))
    return halves_to_floats(reinterpret_cast<const std::uint16_t*>(s), reinterpret_cast<float*>(d),
                            channels);
  // Half on either side: chunk by chunk through float, the halves converted in bulk (F16C where
  // the CPU has it; the same bits as Imath pixel by pixel). Each chunk is read whole into the
  // stack before it is written, and a destination not after the source and not wider never
  // reaches source pixels of a later chunk, so the in-place packing still holds.
  constexpr std::int64_t kC = 256;
  float w[kC * 4];
  std::uint16_t h[kC * 4];
  const std::size_t sb = bytes_per_pixel(from), db = bytes_per_pixel(to);
  for (std::int64_t i0 = 0; i0 < n; i0 += kC) {
    const std::size_t m = static_cast<std::size_t>(std::min(kC, n - i0));
    const std::byte* sp = s + static_cast<std::size_t>(i0) * sb;
    std::byte* dp = d + static_cast<std::size_t>(i0) * db;
    // Halves and bytes are read and written where they lie when aligned as their type (no
    // staging copy); the chunk's floats are all read before any byte of it is written.
    switch (from) {
      case ColorFormat::rgba16f:
        if (aligned(sp, 2)) {
          halves_to_floats(reinterpret_cast<const std::uint16_t*>(sp), w, 4 * m);
        } else {
          std::memcpy(h, sp, m * sb);
          halves_to_floats(h, w, 4 * m);
        }
        break;
      case ColorFormat::rgba8:
        to_floats(reinterpret_cast<const std::uint8_t*>(sp), w, 4 * m);
        break;
      case ColorFormat::rgba32f:
        std::memcpy(w, sp, m * sb);
        break;
    }
    switch (to) {
      case ColorFormat::rgba16f:
        if (aligned(dp, 2)) {
          floats_to_halves(w, reinterpret_cast<std::uint16_t*>(dp), 4 * m);
        } else {
          floats_to_halves(w, h, 4 * m);
          std::memcpy(dp, h, m * db);
        }
        break;
      case ColorFormat::rgba8:
        to_unorm8(w, reinterpret_cast<std::uint8_t*>(dp), 4 * m);
        break;
      case ColorFormat::rgba32f:
        std::memcpy(dp, w, m * db);
        break;
    }
  }
}

}  // namespace kernels_detail

void convert_pixels(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n) {
  kSimdConvert ? simd::convert_pixels(from, src, to, dst, n)
               : scalar::convert_pixels(from, src, to, dst, n);
}

}  // namespace numacomp
