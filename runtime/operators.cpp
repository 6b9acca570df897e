#include "runtime/operators.hpp"

#include <Imath/half.h>

#include "runtime/error.hpp"

namespace numacomp {

std::string_view to_string(Mode m) {
  switch (m) {
    case Mode::z:
      return "z";
    case Mode::over:
      return "over";
    case Mode::depth:
      return "depth";
  }
  return "invalid";
}

Mode parse_mode(std::string_view s) {
  if (s == "z") return Mode::z;
  if (s == "over") return Mode::over;
  if (s == "depth") return Mode::depth;
  throw Error("unknown mode '" + std::string(s) + "' (expected z, over or depth)");
}

namespace {

inline float h2f(std::uint16_t b) {
  Imath::half h;
  h.setBits(b);
  return static_cast<float>(h);
}
inline std::uint16_t f2h(float v) {
  return Imath::half(v).bits();
}

template <class P>
void over_range(const void* front, const void* back, void* out, std::int64_t n) {
  const P* f = static_cast<const P*>(front);
  const P* b = static_cast<const P*>(back);
  P* o = static_cast<P*>(out);
  for (std::int64_t i = 0; i < n; ++i) o[i] = over(f[i], b[i]);
}

template <class P>
void z_range(const void* cf, const float* zf, const void* cb, const float* zb, void* cout,
             float* zout, std::int64_t n) {
  const P* f = static_cast<const P*>(cf);
  const P* b = static_cast<const P*>(cb);
  P* o = static_cast<P*>(cout);
  for (std::int64_t i = 0; i < n; ++i) {
    const bool front = zf[i] <= zb[i];
    o[i] = front ? f[i] : b[i];
    zout[i] = front ? zf[i] : zb[i];
  }
}

}  // namespace

Rgba16f over(Rgba16f f, Rgba16f b) {
  const Rgba32f r = over(Rgba32f{h2f(f.r), h2f(f.g), h2f(f.b), h2f(f.a)},
                         Rgba32f{h2f(b.r), h2f(b.g), h2f(b.b), h2f(b.a)});
  return {f2h(r.r), f2h(r.g), f2h(r.b), f2h(r.a)};
}

void blend_over(ColorFormat fmt, const void* front, const void* back, void* out, std::int64_t n) {
  switch (fmt) {
    case ColorFormat::rgba8:
      return over_range<Rgba8>(front, back, out, n);
    case ColorFormat::rgba16f:
      return over_range<Rgba16f>(front, back, out, n);
    case ColorFormat::rgba32f:
      return over_range<Rgba32f>(front, back, out, n);
  }
}

void blend_z(ColorFormat fmt, const void* cf, const float* zf, const void* cb, const float* zb,
             void* cout, float* zout, std::int64_t n) {
  switch (fmt) {
    case ColorFormat::rgba8:
      return z_range<Rgba8>(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba16f:
      return z_range<Rgba16f>(cf, zf, cb, zb, cout, zout, n);
    case ColorFormat::rgba32f:
      return z_range<Rgba32f>(cf, zf, cb, zb, cout, zout, n);
  }
}

}  // namespace numacomp
