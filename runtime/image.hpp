// Images: width x height pixels, row-major from the top row, colour RGBA premultiplied by alpha in
// one of three formats, and optional float32 depth. An empty pixel has alpha 0 (colour 0) and depth
// +infinity.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

namespace numacomp {

enum class ColorFormat : std::uint8_t {
  rgba8,    // 8-bit unsigned normalised, value v means v/255
  rgba16f,  // IEEE 754 binary16 (stored as raw bits, see Rgba16f)
  rgba32f,  // IEEE 754 binary32
};

std::size_t bytes_per_pixel(ColorFormat f);
std::string_view to_string(ColorFormat f);
ColorFormat parse_color_format(std::string_view s);  // throws Error on unknown names

inline constexpr float kEmptyDepth = std::numeric_limits<float>::infinity();

// Pixel layouts. All are four channels R, G, B, A in that order with no padding.
struct Rgba8 {
  std::uint8_t r, g, b, a;
};
struct Rgba16f {  // raw binary16 bits; host code converts with Imath::half, device code with __half
  std::uint16_t r, g, b, a;
};
struct Rgba32f {
  float r, g, b, a;
};

struct ImageDesc {
  std::int64_t width = 0;
  std::int64_t height = 0;
  ColorFormat color = ColorFormat::rgba32f;
  bool depth = false;

  std::int64_t pixels() const { return width * height; }
  std::size_t color_bytes() const {
    return static_cast<std::size_t>(pixels()) * bytes_per_pixel(color);
  }
  std::size_t depth_bytes() const {
    return depth ? static_cast<std::size_t>(pixels()) * sizeof(float) : 0;
  }
  bool operator==(const ImageDesc&) const = default;
  std::string to_string() const;  // e.g. "509x503 rgba8+depth"
};

// Non-owning read-only view of caller memory: colour is desc.pixels() pixels of desc.color,
// depth (when desc.depth) desc.pixels() floats. Lets callers composite their buffers without a
// copy.
class ConstImageView {
 public:
  ConstImageView() = default;
  ConstImageView(const ImageDesc& desc, const void* color, const float* depth)
      : desc_(desc), color_(static_cast<const std::byte*>(color)), depth_(depth) {}
  const ImageDesc& desc() const { return desc_; }
  const std::byte* color() const { return color_; }
  const float* depth() const { return depth_; }
  template <class P>
  const P* pixels() const {
    return reinterpret_cast<const P*>(color_);
  }

 private:
  ImageDesc desc_{};
  const std::byte* color_ = nullptr;
  const float* depth_ = nullptr;
};

// Non-owning writable view of caller memory.
class ImageView {
 public:
  ImageView() = default;
  ImageView(const ImageDesc& desc, void* color, float* depth)
      : desc_(desc), color_(static_cast<std::byte*>(color)), depth_(depth) {}
  const ImageDesc& desc() const { return desc_; }
  std::byte* color() const { return color_; }
  float* depth() const { return depth_; }
  template <class P>
  P* pixels() const {
    return reinterpret_cast<P*>(color_);
  }
  operator ConstImageView() const { return ConstImageView(desc_, color_, depth_); }
  bool empty() const { return color_ == nullptr; }

 private:
  ImageDesc desc_{};
  std::byte* color_ = nullptr;
  float* depth_ = nullptr;
};

// Owning image. New images are empty (alpha 0, depth +infinity).
class Image {
 public:
  Image() = default;
  explicit Image(const ImageDesc& desc);
  const ImageDesc& desc() const { return desc_; }
  ImageView view() {
    return ImageView(desc_, color_.data(), desc_.depth ? depth_.data() : nullptr);
  }
  ConstImageView view() const {
    return ConstImageView(desc_, color_.data(), desc_.depth ? depth_.data() : nullptr);
  }
  operator ConstImageView() const { return view(); }
  void clear();  // every pixel empty

  // Convenience accessors (float RGBA regardless of format) for tests and tools, not hot paths.
  Rgba32f get(std::int64_t i) const;
  void set(std::int64_t i, Rgba32f c);
  float depth(std::int64_t i) const {
    return desc_.depth ? depth_[static_cast<std::size_t>(i)] : kEmptyDepth;
  }
  void set_depth(std::int64_t i, float z) { depth_[static_cast<std::size_t>(i)] = z; }

 private:
  ImageDesc desc_{};
  std::vector<std::byte> color_;
  std::vector<float> depth_;
};

// Which tiles of a partial image hold fragments (the GPU's sparse encoding): one byte per tile of
// kSide x kSide pixels, row-major, tiles_x = across(width) tiles a row and across(height) rows of
// them, the last column and row cut at the image's edge. A zero byte says the tile is empty: its
// pixels are composited as empty (colour 0, depth +infinity) and are never read, whatever they
// hold; any other byte says it may hold fragments, which are then read as they are.
struct TileMask {
  static constexpr std::int64_t kSide = 32;
  static constexpr std::int64_t across(std::int64_t pixels) { return (pixels + kSide - 1) / kSide; }
  // The tiles (flag bytes) of a width x height image.
  static constexpr std::int64_t count_for(std::int64_t width, std::int64_t height) {
    return across(width) * across(height);
  }
  std::uint8_t* flags = nullptr;
  std::int64_t tiles_x = 0, tiles_y = 0;
  std::int64_t count() const { return tiles_x * tiles_y; }
};

// Reads pixel i of any view as float RGBA (rgba8 as v/255, half widened exactly).
Rgba32f load_pixel(const ConstImageView& v, std::int64_t i);

// Copies pixels [begin, end) of src into dst (same size, any formats), converting colour:
// to rgba8 by clamping to [0,1] and rounding to nearest (v*255 + 0.5, floor); to half by
// round-to-nearest-even. Depth is copied when both have it, set to +infinity when only dst has it.
void convert(const ConstImageView& src, const ImageView& dst, std::int64_t begin, std::int64_t end);
inline void convert(const ConstImageView& src, const ImageView& dst) {
  convert(src, dst, 0, src.desc().pixels());
}

}  // namespace numacomp
