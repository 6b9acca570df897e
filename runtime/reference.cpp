#include "runtime/reference.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "runtime/error.hpp"

namespace numacomp {

std::array<double, 4> load_pixel_exact(const ConstImageView& v, std::int64_t i) {
  if (v.desc().color == ColorFormat::rgba8) {
    const Rgba8 p = v.pixels<Rgba8>()[i];
    return {p.r / 255.0, p.g / 255.0, p.b / 255.0, p.a / 255.0};
  }
  const Rgba32f c = load_pixel(v, i);
  return {c.r, c.g, c.b, c.a};
}

ReferenceImage reference_composite(std::span<const ConstImageView> inputs, Mode mode,
                                   const std::vector<int>& order_in, ColorFormat precision) {
  if (inputs.empty()) throw Error("reference_composite: no inputs");
  const std::int64_t w = inputs[0].desc().width, h = inputs[0].desc().height, n = w * h;
  const int p = static_cast<int>(inputs.size());
  std::vector<int> order = order_in;
  if (order.empty())
    for (int r = 0; r < p; ++r) order.push_back(r);
  if (static_cast<int>(order.size()) != p)
    throw Error("reference_composite: order size differs from input count");

  // Quantise every input to the working precision, as the engine does on input.
  std::vector<Image> q;
  for (const ConstImageView& in : inputs) {
    if (in.desc().width != w || in.desc().height != h)
      throw Error("reference_composite: input sizes differ");
    if (mode != Mode::over && !in.desc().depth)
      throw Error("reference_composite: z and depth modes need depth");
    Image img(ImageDesc{w, h, precision, mode != Mode::over});
    convert(in, img.view());
    q.push_back(std::move(img));
  }

  ReferenceImage ref;
  ref.width = w;
  ref.height = h;
  ref.color.assign(static_cast<std::size_t>(n), {0, 0, 0, 0});
  if (mode != Mode::over)
    ref.depth.assign(static_cast<std::size_t>(n), std::numeric_limits<double>::infinity());
  for (std::int64_t i = 0; i < n; ++i) {
    auto& out = ref.color[static_cast<std::size_t>(i)];
    if (mode != Mode::over) {
      double best = std::numeric_limits<double>::infinity();
      int winner = order[0];
      for (int r : order) {  // front to back: a strictly nearer fragment replaces the current one
        double z = q[static_cast<std::size_t>(r)].depth(i);
        if (std::isnan(z)) z = std::numeric_limits<double>::infinity();
        if (z < best) best = z, winner = r;
      }
      // No fragment nearer than +infinity: the pixel is empty, whatever colour the inputs carry.
      // Depth mode carries no colour: the result is depth alone, colour stays empty.
      if (mode == Mode::z && best < std::numeric_limits<double>::infinity())
        out = load_pixel_exact(q[static_cast<std::size_t>(winner)].view(), i);
      ref.depth[static_cast<std::size_t>(i)] = best;
    } else {
      for (auto it = order.rbegin(); it != order.rend();
           ++it) {  // back to front: out = c + (1 - a) out
        const std::array<double, 4> c =
            load_pixel_exact(q[static_cast<std::size_t>(*it)].view(), i);
        const double t = 1.0 - c[3];
        out = {c[0] + t * out[0], c[1] + t * out[1], c[2] + t * out[2], c[3] + t * out[3]};
      }
    }
  }
  return ref;
}

double unit_in_last_place(ColorFormat f) {
  switch (f) {
    case ColorFormat::rgba8:
      return 1.0 / 255.0;
    case ColorFormat::rgba16f:
      return std::ldexp(1.0, -10);
    case ColorFormat::rgba32f:
      return std::ldexp(1.0, -23);
  }
  return 0;
}

ErrorStats compare(const ConstImageView& out, const ReferenceImage& ref) {
  if (out.desc().width != ref.width || out.desc().height != ref.height)
    throw Error("compare: sizes differ");
  const std::int64_t n = ref.width * ref.height;
  const double ulp = unit_in_last_place(out.desc().color);
  ErrorStats s;
  double sum2 = 0, sum = 0, peak = 1;
  for (std::int64_t i = 0; i < n; ++i) {
    const std::array<double, 4> v = load_pixel_exact(out, i);
    for (int ch = 0; ch < 4; ++ch) {
      const double r = ref.color[static_cast<std::size_t>(i)][static_cast<std::size_t>(ch)];
      const double e = v[static_cast<std::size_t>(ch)] - r;
      s.max_abs = std::max(s.max_abs, std::abs(e));
      sum2 += e * e;
      sum += e;
      peak = std::max(peak, std::abs(r));
    }
    if (!ref.depth.empty()) {
      const double z = out.desc().depth ? static_cast<double>(out.depth()[i])
                                        : std::numeric_limits<double>::infinity();
      if (z != ref.depth[static_cast<std::size_t>(i)]) ++s.depth_mismatches;
    }
  }
  const double count = static_cast<double>(std::max<std::int64_t>(n, 1) * 4);
  s.rmse = std::sqrt(sum2 / count);
  s.psnr = s.rmse == 0 ? std::numeric_limits<double>::infinity() : 20.0 * std::log10(peak / s.rmse);
  s.max_ulp = s.max_abs / ulp;
  s.mean_ulp = sum / count / ulp;
  return s;
}

}  // namespace numacomp
