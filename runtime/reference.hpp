// A serial float64 reference compositor and error metrics against it. Every collective is
// checked against this; `numacomp bench --accuracy` measures precision choices with it.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp {

struct ReferenceImage {
  std::int64_t width = 0, height = 0;
  std::vector<std::array<double, 4>> color;  // premultiplied RGBA
  std::vector<double> depth;                 // +infinity where empty; empty vector in over mode
};

// Composites inputs[r] (rank r's image) in visibility order `order` (front to back; empty means
// rank order). Each input is first quantised to `precision` exactly as the engine does on input,
// so the reference measures compositing error only. z mode: nearer wins, ties go to the earlier
// position, NaN and +infinity depth are empty (colour 0); depth mode: the same on depth alone,
// colour 0. over mode: front-to-back premultiplied over in double.
ReferenceImage reference_composite(std::span<const ConstImageView> inputs, Mode mode,
                                   const std::vector<int>& order, ColorFormat precision);

// Pixel i as exact doubles: rgba8 as v / 255 computed in double (through a float it would be off
// by up to 2^-25 relative, which is not compositing error), half and float widened exactly.
std::array<double, 4> load_pixel_exact(const ConstImageView& v, std::int64_t i);

struct ErrorStats {
  double max_abs = 0;   // max |out - ref| over all colour channels (in [0,1] units)
  double rmse = 0;      // root mean square over all colour channels
  double psnr = 0;      // 20 log10(peak / rmse), peak = max(1, max |ref|); +inf when exact
  double max_ulp = 0;   // max_abs in units of the format's last place at 1.0 (rgba8: 1/255)
  double mean_ulp = 0;  // mean signed error (out - ref) in the same units: the bias
  std::int64_t depth_mismatches = 0;  // pixels whose depth differs (z mode)
};

// Compares a whole image with the reference (colour channels, and depth when the reference has it).
ErrorStats compare(const ConstImageView& out, const ReferenceImage& ref);

// One unit in the last place at 1.0 for a format: 1/255, 2^-10 (half), 2^-23 (float).
double unit_in_last_place(ColorFormat f);

}  // namespace numacomp
