#include "apps/scene.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "runtime/error.hpp"

namespace numacomp::apps {

namespace {

Vec3 operator+(Vec3 a, Vec3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
Vec3 operator-(Vec3 a, Vec3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
Vec3 operator*(double s, Vec3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
double dot(Vec3 a, Vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
Vec3 normalize(Vec3 a) {
  return (1.0 / std::sqrt(dot(a, a))) * a;
}

// splitmix64: a tiny generator whose output is the same on every platform and compiler, which
// std::uniform_real_distribution does not promise; every rank must build the same scene.
struct Rng {
  std::uint64_t s;
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
};

// A hash of (seed, rank, pixel) to [0, 1), for synthetic images without a sequential generator.
double hash01(std::uint64_t a, std::uint64_t b, std::uint64_t c) {
  Rng r{a * 0x100000001b3ull ^ b * 0xc2b2ae3d27d4eb4full ^ c * 0x165667b19e3779f9ull};
  return r.uniform();
}

Vec3 hue(double h, double s, double v) {  // HSV to RGB, h in [0, 1)
  const double k[3] = {5, 3, 1};
  double rgb[3];
  for (int i = 0; i < 3; ++i) {
    const double t = std::fmod(k[i] + 6 * h, 6.0);
    rgb[i] = v - v * s * std::max(0.0, std::min({t, 4 - t, 1.0}));
  }
  return {rgb[0], rgb[1], rgb[2]};
}

// The fixed pinhole camera (see scene.hpp).
struct Camera {
  Vec3 eye{0, 0, 5.0};
  double tan_half = std::tan(20.0 * 3.14159265358979323846 / 180.0);
  std::int64_t width, height;
  Vec3 ray(std::int64_t x, std::int64_t y) const {
    const double aspect = static_cast<double>(width) / static_cast<double>(height);
    const double u =
        ((static_cast<double>(x) + 0.5) / static_cast<double>(width) * 2 - 1) * tan_half * aspect;
    const double v =
        (1 - (static_cast<double>(y) + 0.5) / static_cast<double>(height) * 2) * tan_half;
    return normalize({u, v, -1});
  }
};

// Nearest t > eps where the ray hits sphere s, or +infinity.
double hit(const Sphere& s, Vec3 origin, Vec3 dir, double eps = 1e-9) {
  const Vec3 oc = origin - s.center;
  const double b = dot(oc, dir);
  const double c = dot(oc, oc) - s.radius * s.radius;
  const double disc = b * b - c;
  if (disc < 0) return INFINITY;
  const double q = std::sqrt(disc);
  if (-b - q > eps) return -b - q;
  if (-b + q > eps) return -b + q;
  return INFINITY;
}

float encode(double linear) {  // display encoding for the PNG, see scene.hpp
  return static_cast<float>(std::pow(std::clamp(linear, 0.0, 1.0), 1 / 2.2));
}

void render_spheres(const Scene& scene, const Camera& cam, int rank, int ranks, Image& img) {
  const Vec3 light = normalize({0.6, 0.75, 0.8});
  for (std::int64_t y = 0; y < cam.height; ++y) {
    for (std::int64_t x = 0; x < cam.width; ++x) {
      const Vec3 dir = cam.ray(x, y);
      double best = INFINITY;
      const Sphere* s = nullptr;
      for (std::size_t i = static_cast<std::size_t>(rank); i < scene.spheres.size();
           i += static_cast<std::size_t>(ranks)) {
        const double t = hit(scene.spheres[i], cam.eye, dir);
        if (t < best) best = t, s = &scene.spheres[i];
      }
      if (!s) continue;
      const Vec3 p = cam.eye + best * dir;
      const Vec3 n = normalize(p - s->center);
      // Every rank holds the whole scene, so shadows may come from any sphere, not only its own.
      bool shadow = false;
      for (const Sphere& o : scene.spheres)
        if (&o != s && hit(o, p, light, 1e-6) < INFINITY) {
          shadow = true;
          break;
        }
      const double diffuse = shadow ? 0.0 : std::max(0.0, dot(n, light));
      const Vec3 h = normalize(light - dir);
      const double spec = shadow ? 0.0 : 0.4 * std::pow(std::max(0.0, dot(n, h)), 48.0);
      const double ambient = 0.08 + 0.07 * (0.5 + 0.5 * n.y);  // a little sky light from above
      const Vec3 c = (ambient + 0.85 * diffuse) * s->color + Vec3{spec, spec, spec};
      const std::int64_t i = y * cam.width + x;
      img.set(i, {encode(c.x), encode(c.y), encode(c.z), 1.0f});
      img.set_depth(i, static_cast<float>(best));
    }
  }
}

// Emission-absorption ray marching through this rank's slab, front to back, premultiplied.
void render_slab(const Scene& scene, const Camera& cam, int position, int ranks, Image& img) {
  const double depth = scene.slab_near - scene.slab_far;
  const double z_front = scene.slab_near - depth * position / ranks;
  const double z_back = scene.slab_near - depth * (position + 1) / ranks;
  constexpr int kTotalSteps = 256;  // over the whole volume; each slab takes its share
  const int steps = std::max(1, (kTotalSteps + ranks - 1) / ranks);
  for (std::int64_t y = 0; y < cam.height; ++y) {
    for (std::int64_t x = 0; x < cam.width; ++x) {
      const Vec3 dir = cam.ray(x, y);
      const double t0 = (z_front - cam.eye.z) / dir.z, t1 = (z_back - cam.eye.z) / dir.z;
      const double dt = (t1 - t0) / steps;
      double transmittance = 1, r = 0, g = 0, b = 0;
      for (int k = 0; k < steps && transmittance > 1e-4; ++k) {
        const Vec3 p = cam.eye + (t0 + (k + 0.5) * dt) * dir;
        double sigma = 0;
        Vec3 emit;
        for (const Blob& bl : scene.blobs) {
          const Vec3 d = p - bl.center;
          const double d2 = dot(d, d);
          if (d2 > 9 * bl.sigma * bl.sigma) continue;  // beyond 3 sigma: negligible
          const double s = bl.density * std::exp(-d2 / (2 * bl.sigma * bl.sigma));
          sigma += s;
          emit = emit + s * bl.color;
        }
        if (sigma <= 0) continue;
        const double alpha = 1 - std::exp(-sigma * dt);
        const double w = transmittance * alpha / sigma;  // emission colour is emit / sigma
        r += w * emit.x;
        g += w * emit.y;
        b += w * emit.z;
        transmittance *= 1 - alpha;
      }
      if (transmittance < 1) {
        img.set(y * cam.width + x, {static_cast<float>(r), static_cast<float>(g),
                                    static_cast<float>(b), static_cast<float>(1 - transmittance)});
      }
    }
  }
}

}  // namespace

std::string Scene::describe() const {
  if (mode == Mode::z) return std::to_string(spheres.size()) + " spheres";
  return std::to_string(blobs.size()) + " translucent blobs in depth slabs";
}

Scene make_scene(Mode mode, int objects, std::uint32_t seed) {
  if (objects < 0) throw Error("the number of objects must be >= 0 (0 = default)");
  Scene scene;
  scene.mode = mode;
  Rng rng{0x6e756d61636f6d70ull ^ seed};  // "numacomp"
  if (mode == Mode::z) {
    const int n = objects ? objects : 40;
    for (int i = 0; i < n; ++i) {
      Sphere s;
      s.center = {rng.uniform(-1.35, 1.35), rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)};
      s.radius = rng.uniform(0.12, 0.34);
      s.color = hue(rng.uniform(), rng.uniform(0.5, 0.85), rng.uniform(0.75, 1.0));
      scene.spheres.push_back(s);
    }
  } else {
    const int n = objects ? objects : 14;
    for (int i = 0; i < n; ++i) {
      Blob b;
      b.center = {rng.uniform(-1.0, 1.0), rng.uniform(-0.9, 0.9), rng.uniform(-1.0, 1.0)};
      b.sigma = rng.uniform(0.18, 0.42);
      b.density = rng.uniform(2.0, 6.0);
      b.color = hue(rng.uniform(), rng.uniform(0.45, 0.8), rng.uniform(0.8, 1.0));
      scene.blobs.push_back(b);
    }
  }
  return scene;
}

Image render_part(const Scene& scene, std::int64_t width, std::int64_t height, int rank, int ranks,
                  const std::vector<int>& order) {
  if (width <= 0 || height <= 0)
    throw Error("image size must be positive, got " + std::to_string(width) + "x" +
                std::to_string(height));
  if (ranks < 1 || rank < 0 || rank >= ranks) throw Error("render_part: rank out of range");
  Image img(ImageDesc{width, height, ColorFormat::rgba32f, scene.mode == Mode::z});
  const Camera cam{.width = width, .height = height};
  if (scene.mode == Mode::z) {
    render_spheres(scene, cam, rank, ranks, img);
  } else {
    int position = rank;
    if (!order.empty()) {
      if (static_cast<int>(order.size()) != ranks)
        throw Error("render_part: order has the wrong size");
      position = static_cast<int>(std::find(order.begin(), order.end(), rank) - order.begin());
      if (position == ranks) throw Error("render_part: rank missing from the order");
    }
    render_slab(scene, cam, position, ranks, img);
  }
  return img;
}

Pattern parse_pattern(std::string_view s) {
  if (s == "rows") return Pattern::rows;
  if (s == "rects") return Pattern::rects;
  if (s == "random") return Pattern::random;
  throw Error("unknown pattern '" + std::string(s) + "' (expected rows, rects or random)");
}

Image synthetic_part(std::int64_t width, std::int64_t height, Mode mode, double active, int rank,
                     int ranks, std::uint32_t seed, Pattern pattern) {
  if (width <= 0 || height <= 0)
    throw Error("image size must be positive, got " + std::to_string(width) + "x" +
                std::to_string(height));
  if (!(active >= 0 && active <= 1))
    throw Error("--active must be in [0, 1], got " + std::to_string(active));
  if (ranks < 1 || rank < 0 || rank >= ranks) throw Error("synthetic_part: rank out of range");
  const bool depth = mode != Mode::over;
  Image img(ImageDesc{width, height, ColorFormat::rgba32f, depth});
  const std::int64_t n = width * height;
  const auto r64 = static_cast<std::uint64_t>(rank);
  auto put = [&](std::int64_t i) {
    const auto u = [&](int c) { return hash01(seed, r64, static_cast<std::uint64_t>(4 * i + c)); };
    const float a = depth ? 1.0f : static_cast<float>(0.25 + 0.75 * u(3));
    img.set(i, {a * static_cast<float>(u(0)), a * static_cast<float>(u(1)),
                a * static_cast<float>(u(2)), a});
    if (depth) img.set_depth(i, static_cast<float>(1 + u(3)));
  };
  switch (pattern) {
    case Pattern::rows: {
      const auto count =
          std::clamp<std::int64_t>(std::llround(active * static_cast<double>(n)), 0, n);
      const std::int64_t start = static_cast<std::int64_t>(rank) * n / ranks;
      for (std::int64_t j = 0; j < count; ++j) put((start + j) % n);
      break;
    }
    case Pattern::random:
      for (std::int64_t i = 0; i < n; ++i)
        if (hash01(seed ^ 0x5eedu, r64, static_cast<std::uint64_t>(i)) < active) put(i);
      break;
    case Pattern::rects: {
      // Four rectangles of the image's aspect, each a quarter of the area, at places drawn from
      // (seed, rank); they may overlap each other, so together they cover about `active`.
      const double side = std::sqrt(active / 4.0);
      const auto rw = static_cast<std::int64_t>(std::llround(side * static_cast<double>(width)));
      const auto rh = static_cast<std::int64_t>(std::llround(side * static_cast<double>(height)));
      for (int q = 0; q < 4; ++q) {
        const auto ux = hash01(seed ^ 0x7ec7u, r64, static_cast<std::uint64_t>(2 * q));
        const auto uy = hash01(seed ^ 0x7ec7u, r64, static_cast<std::uint64_t>(2 * q + 1));
        const auto x0 = static_cast<std::int64_t>(ux * static_cast<double>(width - rw));
        const auto y0 = static_cast<std::int64_t>(uy * static_cast<double>(height - rh));
        for (std::int64_t y = y0; y < y0 + rh; ++y)
          for (std::int64_t x = x0; x < x0 + rw; ++x) put(y * width + x);
      }
      break;
    }
  }
  return img;
}

}  // namespace numacomp::apps
