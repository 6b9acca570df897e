#include "runtime/reference.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "runtime/error.hpp"

namespace numacomp {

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
    if (mode == Mode::z && !in.desc().depth) throw Error("reference_composite: z mode needs depth");
    Image img(ImageDesc{w, h, precision, mode == Mode::z});
    convert(in, img.view());
    q.push_back(std::move(img));
  }

  ReferenceImage ref;
  ref.width = w;
  ref.height = h;
  ref.color.assign(static_cast<std::size_t>(n), {0, 0, 0, 0});
  if (mode == Mode::z)
    ref.depth.assign(static_cast<std::size_t>(n), std::numeric_limits<double>::infinity());
  for (std::int64_t i = 0; i < n; ++i) {
    auto& out = ref.color[static_cast<std::size_t>(i)];
    if (mode == Mode::z) {
      double best = std::numeric_limits<double>::infinity();
      int winner = order[0];
      for (int r : order) {  // front to back: a strictly nearer fragment replaces the current one
        double z = q[static_cast<std::size_t>(r)].depth(i);
        if (std::isnan(z)) z = std::numeric_limits<double>::infinity();
        if (z < best) best = z, winner = r;
      }
      const Rgba32f c = q[static_cast<std::size_t>(winner)].get(i);
      out = {c.r, c.g, c.b, c.a};
      ref.depth[static_cast<std::size_t>(i)] = best;
    } else {
      for (auto it = order.rbegin(); it != order.rend();
           ++it) {  // back to front: out = c + (1 - a) out
        const Rgba32f c = q[static_cast<std::size_t>(*it)].get(i);
        const double t = 1.0 - static_cast<double>(c.a);
        out = {c.r + t * out[0], c.g + t * out[1], c.b + t * out[2], c.a + t * out[3]};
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
    const Rgba32f c = load_pixel(out, i);
    const float v[4] = {c.r, c.g, c.b, c.a};
    for (int ch = 0; ch < 4; ++ch) {
      const double r = ref.color[static_cast<std::size_t>(i)][static_cast<std::size_t>(ch)];
      const double e = static_cast<double>(v[ch]) - r;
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
