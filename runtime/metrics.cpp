#include "runtime/metrics.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "runtime/error.hpp"

namespace numacomp {

void ErrorSums::add(const ConstImageView& out, const ReferenceImage& ref) {
  if (out.desc().width != ref.width || out.desc().height != ref.height)
    throw Error("ErrorSums::add: output " + out.desc().to_string() + " and reference " +
                std::to_string(ref.width) + "x" + std::to_string(ref.height) + " differ in size");
  const std::int64_t n = ref.width * ref.height;
  for (std::int64_t i = 0; i < n; ++i) {
    const std::array<double, 4> v = load_pixel_exact(out, i);
    const auto& r = ref.color[static_cast<std::size_t>(i)];
    bool differs = false;
    for (int ch = 0; ch < 4; ++ch) {
      const double e = v[static_cast<std::size_t>(ch)] - r[static_cast<std::size_t>(ch)];
      differs = differs || e != 0;
      max_abs = std::max(max_abs, std::abs(e));
      sum2 += e * e;
      sum += e;
      peak = std::max(peak, std::abs(r[static_cast<std::size_t>(ch)]));
    }
    pixels_differ += differs;
    if (!ref.depth.empty()) {
      const double z = out.desc().depth ? static_cast<double>(out.depth()[i])
                                        : std::numeric_limits<double>::infinity();
      if (z != ref.depth[static_cast<std::size_t>(i)]) ++depth_mismatches;
    }
  }
  channels += 4 * n;
}

ErrorSums& ErrorSums::operator+=(const ErrorSums& o) {
  max_abs = std::max(max_abs, o.max_abs);
  sum2 += o.sum2;
  sum += o.sum;
  peak = std::max(peak, o.peak);
  channels += o.channels;
  depth_mismatches += o.depth_mismatches;
  pixels_differ += o.pixels_differ;
  return *this;
}

ErrorStats ErrorSums::stats(ColorFormat units) const {
  // compare() divides by at least one pixel's channels, so an empty image gives zeros, not NaN.
  const double count = static_cast<double>(std::max<std::int64_t>(channels, 4));
  const double ulp = unit_in_last_place(units);
  ErrorStats s;
  s.max_abs = max_abs;
  s.rmse = std::sqrt(sum2 / count);
  s.psnr = s.rmse == 0 ? std::numeric_limits<double>::infinity() : 20.0 * std::log10(peak / s.rmse);
  s.max_ulp = max_abs / ulp;
  s.mean_ulp = sum / count / ulp;
  s.depth_mismatches = depth_mismatches;
  return s;
}

namespace {

// Rows [y0, y1) of v, for both view types (ConstImageView and ImageView).
template <class View>
View band_of(const View& v, std::int64_t y0, std::int64_t y1) {
  const ImageDesc& d = v.desc();
  if (y0 < 0 || y1 > d.height || y0 > y1)
    throw Error("row_band: rows [" + std::to_string(y0) + ", " + std::to_string(y1) +
                ") are outside the " + d.to_string() + " image");
  const auto off = static_cast<std::size_t>(y0 * d.width);
  return View(ImageDesc{d.width, y1 - y0, d.color, d.depth},
              v.color() + off * bytes_per_pixel(d.color), v.depth() ? v.depth() + off : nullptr);
}

}  // namespace

ConstImageView row_band(const ConstImageView& v, std::int64_t y0, std::int64_t y1) {
  return band_of(v, y0, y1);
}

ImageView row_band(const ImageView& v, std::int64_t y0, std::int64_t y1) {
  return band_of(v, y0, y1);
}

}  // namespace numacomp
