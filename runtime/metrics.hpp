// Error metrics that can be accumulated piece by piece and merged: the definitions of compare() in
// runtime/reference.hpp (max |error|, RMSE, PSNR, error in units of the last place and its mean),
// kept as sums so that a large image can be checked a band of rows at a time, against a
// reference that is never whole in memory (`numacomp bench --accuracy` checks 8192x8192 that
// way), and so that pieces checked on different ranks can be added up.
#pragma once

#include <cstdint>

#include "runtime/image.hpp"
#include "runtime/reference.hpp"

namespace numacomp {

struct ErrorSums {
  double max_abs = 0;  // max |out - ref| over colour channels
  double sum2 = 0;     // sum of (out - ref)^2
  double sum = 0;      // sum of (out - ref): the bias
  double peak = 1;     // max(1, max |ref|), PSNR's peak
  std::int64_t channels = 0;
  std::int64_t depth_mismatches = 0;
  std::int64_t pixels_differ = 0;  // pixels with any colour channel != reference (z: wrong winner)

  // Adds every pixel of `out` against `ref` (same size): colour channels, and depth when the
  // reference has depth (an output without depth counts as +infinity), exactly as compare() does.
  void add(const ConstImageView& out, const ReferenceImage& ref);
  ErrorSums& operator+=(const ErrorSums& o);
  // The statistics, with ulp-based fields in units of unit_in_last_place(units). For a whole
  // image added in one piece this equals compare(out, ref) with units = out's format.
  ErrorStats stats(ColorFormat units) const;
};

// Rows [y0, y1) of an image as a view of its own (a band is contiguous in memory).
ConstImageView row_band(const ConstImageView& v, std::int64_t y0, std::int64_t y1);
ImageView row_band(const ImageView& v, std::int64_t y0, std::int64_t y1);

}  // namespace numacomp
