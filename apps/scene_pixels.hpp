// One pixel of the demo's scenes (apps/scene.hpp), written once for the CPU renderer and the CUDA
// one (apps/render_gpu.cu): the shading is a function of the scene's plain data, the camera and the
// pixel, compiled for host and device alike. The arithmetic is double throughout; the CUDA build
// contracts no multiply-add (-fmad=false, as the host's -ffp-contract=off), so +, -, *, / and sqrt
// round the same on both, and only exp and pow (the volume's absorption, the display encoding and
// the highlights) may differ in their last bits between the C library and CUDA's.
#pragma once

#include <math.h>

#include <cstdint>

#include "apps/scene.hpp"
#include "runtime/pixel_rules.hpp"

namespace numacomp::apps {

NUMACOMP_HD inline Vec3 operator+(Vec3 a, Vec3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
NUMACOMP_HD inline Vec3 operator-(Vec3 a, Vec3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
NUMACOMP_HD inline Vec3 operator*(double s, Vec3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
NUMACOMP_HD inline double dot(Vec3 a, Vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
NUMACOMP_HD inline Vec3 normalize(Vec3 a) {
  return (1.0 / ::sqrt(dot(a, a))) * a;
}
// std::max and std::clamp as they compare (not constexpr-callable from device code).
NUMACOMP_HD inline double larger(double a, double b) {
  return a < b ? b : a;
}
NUMACOMP_HD inline double clamped(double v, double lo, double hi) {
  return v < lo ? lo : hi < v ? hi : v;
}

// The fixed pinhole camera (see scene.hpp); tan_half is tan(20 degrees), computed on the host.
struct Camera {
  Vec3 eye{0, 0, 5.0};
  double tan_half = 0;
  std::int64_t width = 0, height = 0;
  NUMACOMP_HD Vec3 ray(std::int64_t x, std::int64_t y) const {
    const double aspect = static_cast<double>(width) / static_cast<double>(height);
    const double u =
        ((static_cast<double>(x) + 0.5) / static_cast<double>(width) * 2 - 1) * tan_half * aspect;
    const double v =
        (1 - (static_cast<double>(y) + 0.5) / static_cast<double>(height) * 2) * tan_half;
    return normalize({u, v, -1});
  }
};
Camera make_camera(std::int64_t width, std::int64_t height);

// A scene's objects as arrays (host or device memory) and what one rank draws of them: its spheres
// (every `ranks`-th from `rank`) in z mode, the slab at visibility position `rank` in over mode,
// ray-marched in `steps` steps.
struct SceneData {
  const Sphere* spheres = nullptr;
  int sphere_count = 0;
  const Blob* blobs = nullptr;
  int blob_count = 0;
  double slab_near = 0, slab_far = 0;
  int rank = 0, ranks = 1, steps = 1;
};

// A pixel of a partial image: premultiplied display-encoded colour and depth, or nothing (the
// image stays empty there: colour 0, depth +infinity).
struct Fragment {
  bool hit = false;
  float r = 0, g = 0, b = 0, a = 0;
  float depth = 0;
};

NUMACOMP_HD inline float display_encode(double linear) {  // gamma 1/2.2, see scene.hpp
  return static_cast<float>(::pow(clamped(linear, 0.0, 1.0), 1 / 2.2));
}

// Nearest t > eps where the ray hits sphere s, or +infinity.
NUMACOMP_HD inline double hit(const Sphere& s, Vec3 origin, Vec3 dir, double eps = 1e-9) {
  const Vec3 oc = origin - s.center;
  const double b = dot(oc, dir);
  const double c = dot(oc, oc) - s.radius * s.radius;
  const double disc = b * b - c;
  if (disc < 0) return INFINITY;
  const double q = ::sqrt(disc);
  if (-b - q > eps) return -b - q;
  if (-b + q > eps) return -b + q;
  return INFINITY;
}

// z mode: the nearest of this rank's spheres, shaded, with shadows from every sphere.
NUMACOMP_HD inline Fragment sphere_fragment(const SceneData& s, const Camera& cam, std::int64_t x,
                                            std::int64_t y) {
  const Vec3 light = normalize({0.6, 0.75, 0.8});
  const Vec3 dir = cam.ray(x, y);
  double best = INFINITY;
  const Sphere* nearest = nullptr;
  for (int i = s.rank; i < s.sphere_count; i += s.ranks) {
    const double t = hit(s.spheres[i], cam.eye, dir);
    if (t < best) best = t, nearest = &s.spheres[i];
  }
  Fragment f;
  if (!nearest) return f;
  const Vec3 p = cam.eye + best * dir;
  const Vec3 n = normalize(p - nearest->center);
  // Every rank holds the whole scene, so shadows may come from any sphere, not only its own.
  bool shadow = false;
  for (int i = 0; i < s.sphere_count; ++i)
    if (&s.spheres[i] != nearest && hit(s.spheres[i], p, light, 1e-6) < INFINITY) {
      shadow = true;
      break;
    }
  const double diffuse = shadow ? 0.0 : larger(0.0, dot(n, light));
  const Vec3 h = normalize(light - dir);
  const double spec = shadow ? 0.0 : 0.4 * ::pow(larger(0.0, dot(n, h)), 48.0);
  const double ambient = 0.08 + 0.07 * (0.5 + 0.5 * n.y);  // a little sky light from above
  const Vec3 c = (ambient + 0.85 * diffuse) * nearest->color + Vec3{spec, spec, spec};
  f.hit = true;
  f.r = display_encode(c.x);
  f.g = display_encode(c.y);
  f.b = display_encode(c.z);
  f.a = 1.0f;
  f.depth = static_cast<float>(best);
  return f;
}

// over mode: emission-absorption ray marching through this rank's slab, front to back,
// premultiplied.
NUMACOMP_HD inline Fragment slab_fragment(const SceneData& s, const Camera& cam, std::int64_t x,
                                          std::int64_t y) {
  const double depth = s.slab_near - s.slab_far;
  const double z_front = s.slab_near - depth * s.rank / s.ranks;
  const double z_back = s.slab_near - depth * (s.rank + 1) / s.ranks;
  const Vec3 dir = cam.ray(x, y);
  const double t0 = (z_front - cam.eye.z) / dir.z, t1 = (z_back - cam.eye.z) / dir.z;
  const double dt = (t1 - t0) / s.steps;
  double transmittance = 1, r = 0, g = 0, b = 0;
  for (int k = 0; k < s.steps && transmittance > 1e-4; ++k) {
    const Vec3 p = cam.eye + (t0 + (k + 0.5) * dt) * dir;
    double sigma = 0;
    Vec3 emit;
    for (int i = 0; i < s.blob_count; ++i) {
      const Blob& bl = s.blobs[i];
      const Vec3 d = p - bl.center;
      const double d2 = dot(d, d);
      if (d2 > 9 * bl.sigma * bl.sigma) continue;  // beyond 3 sigma: negligible
      const double e = bl.density * ::exp(-d2 / (2 * bl.sigma * bl.sigma));
      sigma += e;
      emit = emit + e * bl.color;
    }
    if (sigma <= 0) continue;
    const double alpha = 1 - ::exp(-sigma * dt);
    const double w = transmittance * alpha / sigma;  // emission colour is emit / sigma
    r += w * emit.x;
    g += w * emit.y;
    b += w * emit.z;
    transmittance *= 1 - alpha;
  }
  Fragment f;
  if (transmittance < 1) {
    f.hit = true;
    f.r = static_cast<float>(r);
    f.g = static_cast<float>(g);
    f.b = static_cast<float>(b);
    f.a = static_cast<float>(1 - transmittance);
    f.depth = INFINITY;
  }
  return f;
}

// What rank `rank` of `ranks` draws of `scene` (arrays pointing into it): its spheres, or the slab
// at its position in `order` (front to back; empty = rank order). Throws Error on a bad order.
SceneData scene_data(const Scene& scene, int rank, int ranks, const std::vector<int>& order);

}  // namespace numacomp::apps
