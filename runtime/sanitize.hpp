// Input checks the engine runs on every frame, and the explicit sanitising it applies when asked.
//
// Why a check at all: one NaN in a colour or alpha channel spreads through `over` to every pixel
// it is blended with (NaN * 0 is NaN, so even an opaque fragment in front does not hide it), and an
// infinite channel becomes NaN as soon as it meets transmittance 0 (inf * 0). The damage then
// depends on the strategy (which pixels meet which), so it is neither reproducible nor traceable
// to the rank that produced it. Converting to rgba8 hides the problem instead (NaN becomes 0), so
// the check looks at the caller's input, before any conversion, whatever the working precision.
//
// The rules (docs/ACCURACY.md gives the derivations and the tests that pin them down):
//
//  - Bad channels. A colour or alpha channel that is NaN, infinite, or finite but too large for the
//    working precision (it would round to infinity there: |v| >= 65520 for rgba16f, the midpoint
//    between half's largest finite value 65504 and 2^16) makes its pixel "bad". A bad pixel in any
//    rank's input is an error (numacomp::Error naming the rank, the number of bad pixels and the
//    first one), unless sanitising is requested; rgba8 inputs can never be bad.
//
//  - Out-of-range premultiplied colour (colour > alpha, or alpha > 1, or negative values, which a
//    float input can hold and rgba8 cannot): not an error, and not clamped in float formats. It is
//    kept as is and blended by the same formula, out = f + (1 - f.a) b, so emissive (additive)
//    fragments such as alpha 0 with colour > 0 add light, and HDR colour up to 65504 (rgba16f) or
//    about 3.4e38 (rgba32f) composites like any other value. Blending can still overflow where the
//    exact sum exceeds the format's range: rgba16f then rounds to +infinity (IEEE), and the
//    reference (double) does not; the tests keep HDR sums in range. In rgba8 the operator
//    saturates: each channel is min(255, f + round((255 - fa) b / 255)) (runtime/operators.hpp),
//    and conversion to rgba8 clamps each channel to [0, 1] on its own, so a colour > alpha input
//    stays colour > alpha after conversion (both are clamped, neither is renormalised).
//
//  - Depth (z mode; not checked here, the engine applies it on input): NaN depth is an empty pixel,
//    +infinity is an empty pixel (its colour does not count), -infinity is the nearest depth there
//    is (it wins against everything but an earlier -infinity fragment in visibility order), and
//    equal depths, +0 and -0 included, go to the fragment earlier in visibility order.
//
// Cost: one pass over the input's channel bits with one compare per channel, vectorised; pixels
// are classified (NaN, infinite or overflow, first index) only in the blocks that contain a bad
// one.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "runtime/image.hpp"
#include "runtime/region.hpp"

namespace numacomp {

// What a check (or a sanitise) of pixels [begin, end) of one image found. A pixel is counted
// once, under the first of nan, infinite, overflow that applies to any of its four channels.
struct NonFiniteCount {
  std::int64_t pixels = 0;    // pixels looked at
  std::int64_t count = 0;     // bad pixels: nan + infinite + overflow
  std::int64_t nan = 0;       // pixels with a NaN channel
  std::int64_t infinite = 0;  // pixels with an infinite channel (and no NaN one)
  std::int64_t overflow = 0;  // pixels with a finite channel too large for the working format
  std::int64_t first = -1;    // index of the first bad pixel, -1 when there is none
  Rgba32f first_value{};      // that pixel's channels, widened to float as they are in the input

  bool ok() const { return count == 0; }
  // Adds the counts of a range that follows this one (first stays the earliest).
  NonFiniteCount& operator+=(const NonFiniteCount& later);
  // One line for an error message, e.g. "input has 3 pixel(s) with NaN or infinite colour/alpha
  // (2 NaN, 1 infinite) of 64; the first is pixel 17 (x 1, y 2) = (nan, 0, 0, 1)". `width` turns
  // the index into coordinates; `precision` names the working format when there is overflow.
  std::string describe(std::int64_t width, ColorFormat precision) const;
};

// Counts bad pixels of `input` (see the rules above) for compositing at `precision`. One pass.
NonFiniteCount count_nonfinite(const ConstImageView& input, ColorFormat precision,
                               std::int64_t begin, std::int64_t end);
inline NonFiniteCount count_nonfinite(const ConstImageView& input, ColorFormat precision) {
  return count_nonfinite(input, precision, 0, input.desc().pixels());
}
// The pixels a compositor reads from `input` with valid region `valid` of its image: all of a
// windowed input (exactly valid.w x valid.h), the rectangle's rows of a full-size one. Indices
// (first) are the input's own. Throws Error when the input is neither.
NonFiniteCount count_nonfinite(const ConstImageView& input, ColorFormat precision,
                               const Rect& valid);

// What sanitising does with a bad pixel.
enum class Sanitize : std::uint8_t {
  off,    // nothing: a bad input is an error (the engine's default)
  zero,   // per channel, so the pixel's good channels survive: NaN becomes 0; an infinite or
          // overflowing colour the largest finite value of the narrower of the image's format and
          // `precision`, sign kept (65504 for rgba16f, FLT_MAX for rgba32f); an infinite or
          // overflowing alpha 1 (positive) or 0 (negative), since a transmittance 1 - alpha of
          // -FLT_MAX would overflow the next blend
  empty,  // the whole pixel becomes empty: colour and alpha 0, depth +infinity (if there is depth)
};
std::string_view to_string(Sanitize s);
Sanitize parse_sanitize(std::string_view s);  // "off" | "zero" | "empty"; throws Error otherwise

// Sanitises pixels [begin, end) of `image` in place for compositing at `precision`, by `policy`,
// and returns what it found (the same counts count_nonfinite gives for the unsanitised pixels).
// With Sanitize::off it only counts. Afterwards count_nonfinite(image, precision) is ok().
// The engine never modifies its caller's input, so it sanitises a copy (see docs/ACCURACY.md).
NonFiniteCount sanitize(const ImageView& image, ColorFormat precision, Sanitize policy,
                        std::int64_t begin, std::int64_t end);
inline NonFiniteCount sanitize(const ImageView& image, ColorFormat precision, Sanitize policy) {
  return sanitize(image, precision, policy, 0, image.desc().pixels());
}
// The pixels of the valid region, as for count_nonfinite above.
NonFiniteCount sanitize(const ImageView& image, ColorFormat precision, Sanitize policy,
                        const Rect& valid);

// Whether pixels [begin, end) of `input` hold a bad channel (the rules above, for `precision`):
// the branch-free test of count_nonfinite alone, for a caller that reads those pixels anyway and
// wants the full count (and its message) only when there is something to report.
bool any_nonfinite(const ConstImageView& input, ColorFormat precision, std::int64_t begin,
                   std::int64_t end);

// What a compositor does with its input under Sanitize::off: throws Error naming the bad pixels of
// `input` in `valid` (count_nonfinite), if there are any.
void require_finite(const ConstImageView& input, ColorFormat precision, const Rect& valid);
// And under zero or empty: `input` itself when it has no bad pixel in `valid`, else a copy in
// `scratch` (reallocated only when its description differs) with them sanitised by `policy`.
ConstImageView sanitized_input(const ConstImageView& input, ColorFormat precision, Sanitize policy,
                               const Rect& valid, Image& scratch);

}  // namespace numacomp
