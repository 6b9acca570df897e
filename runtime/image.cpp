#include "runtime/image.hpp"

#include <algorithm>
#include <cmath>

#include "runtime/error.hpp"
#include "runtime/half.hpp"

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

std::string_view to_string(ColorFormat f) {
  switch (f) {
    case ColorFormat::rgba8:
      return "rgba8";
    case ColorFormat::rgba16f:
      return "rgba16f";
    case ColorFormat::rgba32f:
      return "rgba32f";
  }
  return "invalid";
}

ColorFormat parse_color_format(std::string_view s) {
  if (s == "rgba8") return ColorFormat::rgba8;
  if (s == "rgba16f") return ColorFormat::rgba16f;
  if (s == "rgba32f") return ColorFormat::rgba32f;
  throw Error("unknown colour format '" + std::string(s) +
              "' (expected rgba8, rgba16f or rgba32f)");
}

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

namespace {

// Clamp to [0,1] and round to nearest: floor(v * 255 + 0.5). NaN maps to 0.
inline std::uint8_t float_to_unorm8(float v) {
  if (!(v > 0.0f)) return 0;
  if (v >= 1.0f) return 255;
  return static_cast<std::uint8_t>(v * 255.0f + 0.5f);
}

}  // namespace

Rgba32f load_pixel(const ConstImageView& v, std::int64_t i) {
  switch (v.desc().color) {
    case ColorFormat::rgba8: {
      const Rgba8 p = v.pixels<Rgba8>()[i];
      return {p.r / 255.0f, p.g / 255.0f, p.b / 255.0f, p.a / 255.0f};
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
      v.pixels<Rgba8>()[i] = {float_to_unorm8(c.r), float_to_unorm8(c.g), float_to_unorm8(c.b),
                              float_to_unorm8(c.a)};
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
  if (s.color == d.color) {
    const std::size_t bpp = bytes_per_pixel(s.color);
    std::copy_n(src.color() + begin * bpp, n * bpp, dst.color() + begin * bpp);
  } else {
    for (std::int64_t i = begin; i < end; ++i) store_pixel(dst, i, load_pixel(src, i));
  }
  if (d.depth) {
    if (s.depth)
      std::copy_n(src.depth() + begin, n, dst.depth() + begin);
    else
      std::fill_n(dst.depth() + begin, n, kEmptyDepth);
  }
}

}  // namespace numacomp
