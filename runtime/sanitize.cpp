#include "runtime/sanitize.hpp"

#include <algorithm>
#include <bit>
#include <cfloat>
#include <cstdio>
#include <cstring>

#include "runtime/error.hpp"
#include "runtime/kernels.hpp"
#include "runtime/names.hpp"

namespace numacomp {

namespace {

// Pixels per block of the fast scan: small enough that a block with a bad pixel is cheap to
// classify again, large enough that the per-block branch costs nothing.
constexpr std::int64_t kBlock = 256;

constexpr std::uint32_t kF32Abs = 0x7fffffffu, kF32Inf = 0x7f800000u;
constexpr std::uint16_t kF16Abs = 0x7fffu, kF16Inf = 0x7c00u;
constexpr std::uint16_t kF16Max = 0x7bffu;  // 65504
constexpr std::uint16_t kF16One = 0x3c00u, kF16Zero = 0;

// The smallest float magnitude that rounds to infinity in binary16 (round to nearest even): the
// midpoint 65520 between the largest finite half, 65504, and 2^16 (which is not representable)
// ties to the even neighbour 2^16, i.e. infinity. Everything below 65520 rounds to at most 65504.
constexpr std::uint32_t kF32HalfOverflow = 0x477ff000u;  // 65520.0f
static_assert(std::bit_cast<std::uint32_t>(65520.0f) == kF32HalfOverflow);

// A float channel is bad at or above this magnitude (as bits: for non-negative floats the order of
// the bits is the order of the values, NaNs above infinity).
std::uint32_t f32_limit(ColorFormat precision) {
  return precision == ColorFormat::rgba16f ? kF32HalfOverflow : kF32Inf;
}

enum class Kind { good, overflow, infinite, nan };

Kind kind_f32(std::uint32_t bits, std::uint32_t limit) {
  const std::uint32_t a = bits & kF32Abs;
  if (a > kF32Inf) return Kind::nan;
  if (a == kF32Inf) return Kind::infinite;
  return a >= limit ? Kind::overflow : Kind::good;
}
Kind kind_f16(std::uint16_t bits) {
  const std::uint16_t a = bits & kF16Abs;
  if (a > kF16Inf) return Kind::nan;
  return a == kF16Inf ? Kind::infinite : Kind::good;
}

void tally(NonFiniteCount& c, Kind k, std::int64_t i, const ConstImageView& v) {
  if (k == Kind::good) return;
  ++c.count;
  if (k == Kind::nan) ++c.nan;
  if (k == Kind::infinite) ++c.infinite;
  if (k == Kind::overflow) ++c.overflow;
  if (c.first < 0) {
    c.first = i;
    c.first_value = load_pixel(v, i);
  }
}

// The pixel's kind: the worst of its channels (NaN over infinite over overflow).
Kind pixel_f32(const std::uint32_t* ch, std::uint32_t limit) {
  Kind k = Kind::good;
  for (int c = 0; c < 4; ++c) k = std::max(k, kind_f32(ch[c], limit));
  return k;
}
Kind pixel_f16(const std::uint16_t* ch) {
  Kind k = Kind::good;
  for (int c = 0; c < 4; ++c) k = std::max(k, kind_f16(ch[c]));
  return k;
}

// Calls bad(i, kind) for every bad pixel of [begin, end), scanning block by block: a block whose
// channels all lie below the limit (one vectorised look) is skipped, the others are looked at
// pixel by pixel.
template <class F>
void scan(const ConstImageView& v, ColorFormat precision, std::int64_t begin, std::int64_t end,
          F&& bad) {
  auto blocks = [&](const auto* bits, auto limit, auto kind_of) {
    for (std::int64_t b = begin; b < end; b += kBlock) {
      const std::int64_t e = std::min(end, b + kBlock);
      if (!simd::any_abs_at_least(bits + 4 * b, static_cast<std::size_t>(4 * (e - b)), limit))
        continue;
      for (std::int64_t i = b; i < e; ++i)
        if (const Kind k = kind_of(bits + 4 * i); k != Kind::good) bad(i, k);
    }
  };
  switch (v.desc().color) {
    case ColorFormat::rgba8:
      return;  // every value of every channel is a valid number in [0, 1]
    case ColorFormat::rgba32f: {
      const std::uint32_t limit = f32_limit(precision);
      return blocks(reinterpret_cast<const std::uint32_t*>(v.color()), limit,
                    [&](const std::uint32_t* ch) { return pixel_f32(ch, limit); });
    }
    case ColorFormat::rgba16f:
      return blocks(reinterpret_cast<const std::uint16_t*>(v.color()), kF16Inf,
                    [](const std::uint16_t* ch) { return pixel_f16(ch); });
  }
}

void check_range(const ConstImageView& v, std::int64_t begin, std::int64_t end, const char* who) {
  if (begin < 0 || end > v.desc().pixels() || begin > end)
    throw Error(std::string(who) + ": range [" + std::to_string(begin) + ", " +
                std::to_string(end) + ") is outside the " + v.desc().to_string() + " image");
  if (end > begin && v.color() == nullptr)
    throw Error(std::string(who) + ": colour buffer is null");
}

std::string format_value(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", static_cast<double>(v));
  return buf;
}

}  // namespace

NonFiniteCount& NonFiniteCount::operator+=(const NonFiniteCount& later) {
  if (first < 0 && later.first >= 0) {
    first = later.first;
    first_value = later.first_value;
  }
  pixels += later.pixels;
  count += later.count;
  nan += later.nan;
  infinite += later.infinite;
  overflow += later.overflow;
  return *this;
}

std::string NonFiniteCount::describe(std::int64_t width, ColorFormat precision) const {
  if (ok()) return "input has no NaN or infinite colour/alpha";
  std::string s = "input has " + std::to_string(count) + " of " + std::to_string(pixels) +
                  " pixel(s) with NaN or infinite colour/alpha (";
  std::string parts;
  auto add = [&](std::int64_t n, const std::string& what) {
    if (n == 0) return;
    if (!parts.empty()) parts += ", ";
    parts += std::to_string(n) + " " + what;
  };
  add(nan, "NaN");
  add(infinite, "infinite");
  add(overflow, "too large for " + std::string(to_string(precision)) + ", |v| >= 65520");
  s += parts + "); the first is pixel " + std::to_string(first);
  if (width > 0)
    s += " (x " + std::to_string(first % width) + ", y " + std::to_string(first / width) + ")";
  s += " = (" + format_value(first_value.r) + ", " + format_value(first_value.g) + ", " +
       format_value(first_value.b) + ", " + format_value(first_value.a) + ")";
  return s;
}

bool any_nonfinite(const ConstImageView& input, ColorFormat precision, std::int64_t begin,
                   std::int64_t end) {
  const std::size_t n = static_cast<std::size_t>(std::max<std::int64_t>(end - begin, 0)) * 4;
  switch (input.desc().color) {
    case ColorFormat::rgba8:
      return false;
    case ColorFormat::rgba32f:
      return simd::any_abs_at_least(
          reinterpret_cast<const std::uint32_t*>(input.color()) + 4 * begin, n,
          f32_limit(precision));
    case ColorFormat::rgba16f:
      return simd::any_abs_at_least(
          reinterpret_cast<const std::uint16_t*>(input.color()) + 4 * begin, n, kF16Inf);
  }
  return false;
}

NonFiniteCount count_nonfinite(const ConstImageView& input, ColorFormat precision,
                               std::int64_t begin, std::int64_t end) {
  check_range(input, begin, end, "count_nonfinite");
  NonFiniteCount c;
  c.pixels = end - begin;
  scan(input, precision, begin, end, [&](std::int64_t i, Kind k) { tally(c, k, i, input); });
  return c;
}

namespace {

// Calls f(begin, end) for the input ranges a compositor with valid region `valid` reads.
template <class F>
void for_valid_rows(const ImageDesc& d, const Rect& valid, const char* who, F&& f) {
  if (valid.empty()) return;
  if (d.width == valid.w && d.height == valid.h) return f(std::int64_t{0}, d.pixels());
  if (!valid.inside(d.width, d.height))
    throw Error(std::string(who) + ": valid region " + valid.to_string() +
                " is neither the size of the " + d.to_string() + " input nor inside it");
  for (std::int64_t y = valid.y; y < valid.y + valid.h; ++y)
    f(y * d.width + valid.x, y * d.width + valid.x + valid.w);
}

}  // namespace

NonFiniteCount count_nonfinite(const ConstImageView& input, ColorFormat precision,
                               const Rect& valid) {
  NonFiniteCount c;
  for_valid_rows(input.desc(), valid, "count_nonfinite", [&](std::int64_t b, std::int64_t e) {
    c += count_nonfinite(input, precision, b, e);
  });
  return c;
}

NonFiniteCount sanitize(const ImageView& image, ColorFormat precision, Sanitize policy,
                        const Rect& valid) {
  NonFiniteCount c;
  for_valid_rows(image.desc(), valid, "sanitize", [&](std::int64_t b, std::int64_t e) {
    c += sanitize(image, precision, policy, b, e);
  });
  return c;
}

NUMACOMP_ENUM_NAMES(Sanitize, parse_sanitize, "sanitise policy", "off", "zero", "empty")

NonFiniteCount sanitize(const ImageView& image, ColorFormat precision, Sanitize policy,
                        std::int64_t begin, std::int64_t end) {
  check_range(image, begin, end, "sanitize");
  NonFiniteCount c;
  c.pixels = end - begin;
  const ImageDesc& d = image.desc();
  // The largest finite value of the narrower of the image's format and the working precision.
  const float f32_max = precision == ColorFormat::rgba16f ? 65504.0f : FLT_MAX;
  const std::uint32_t f32_limit_bits = f32_limit(precision);
  scan(image, precision, begin, end, [&](std::int64_t i, Kind k) {
    tally(c, k, i, image);
    if (policy == Sanitize::off) return;
    if (policy == Sanitize::empty) {
      std::memset(image.color() + static_cast<std::size_t>(i) * bytes_per_pixel(d.color), 0,
                  bytes_per_pixel(d.color));
      if (d.depth && image.depth()) image.depth()[i] = kEmptyDepth;
      return;
    }
    if (d.color == ColorFormat::rgba32f) {
      auto* ch = reinterpret_cast<std::uint32_t*>(image.color()) + 4 * i;
      for (int j = 0; j < 4; ++j) {
        const Kind kj = kind_f32(ch[j], f32_limit_bits);
        const bool negative = (ch[j] & ~kF32Abs) != 0;
        if (kj == Kind::nan) ch[j] = 0;
        if (kj == Kind::infinite || kj == Kind::overflow)
          ch[j] = j == 3 ? std::bit_cast<std::uint32_t>(negative ? 0.0f : 1.0f)
                         : (ch[j] & ~kF32Abs) | std::bit_cast<std::uint32_t>(f32_max);
      }
    } else {  // rgba16f (rgba8 never has a bad pixel)
      auto* ch = reinterpret_cast<std::uint16_t*>(image.color()) + 4 * i;
      for (int j = 0; j < 4; ++j) {
        const Kind kj = kind_f16(ch[j]);
        const bool negative = (ch[j] & ~kF16Abs) != 0;
        if (kj == Kind::nan) ch[j] = 0;
        if (kj == Kind::infinite)
          ch[j] = j == 3 ? (negative ? kF16Zero : kF16One)
                         : static_cast<std::uint16_t>((ch[j] & ~kF16Abs) | kF16Max);
      }
    }
  });
  return c;
}

void require_finite(const ConstImageView& input, ColorFormat precision, const Rect& valid) {
  const NonFiniteCount bad = count_nonfinite(input, precision, valid);
  if (!bad.ok())
    throw Error(bad.describe(input.desc().width, precision) +
                " (CompositeOptions::sanitize replaces them on request)");
}

ConstImageView sanitized_input(const ConstImageView& input, ColorFormat precision, Sanitize policy,
                               const Rect& valid, Image& scratch) {
  if (count_nonfinite(input, precision, valid).ok()) return input;
  if (!(scratch.desc() == input.desc())) scratch = Image(input.desc());
  convert(input, scratch.view());
  sanitize(scratch.view(), precision, policy, valid);
  return scratch.view();
}

}  // namespace numacomp
