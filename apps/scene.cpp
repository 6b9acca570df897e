#include "apps/scene.hpp"

#include "apps/scene_pixels.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "runtime/error.hpp"

namespace numacomp::apps {

namespace {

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

Camera make_camera(std::int64_t width, std::int64_t height) {
  Camera cam;
  cam.tan_half = std::tan(20.0 * 3.14159265358979323846 / 180.0);
  cam.width = width;
  cam.height = height;
  return cam;
}

SceneData scene_data(const Scene& scene, int rank, int ranks, const std::vector<int>& order) {
  if (ranks < 1 || rank < 0 || rank >= ranks) throw Error("render_part: rank out of range");
  SceneData d;
  d.spheres = scene.spheres.data();
  d.sphere_count = static_cast<int>(scene.spheres.size());
  d.blobs = scene.blobs.data();
  d.blob_count = static_cast<int>(scene.blobs.size());
  d.slab_near = scene.slab_near;
  d.slab_far = scene.slab_far;
  d.rank = rank;
  d.ranks = ranks;
  if (scene.mode != Mode::z && !order.empty()) {
    if (static_cast<int>(order.size()) != ranks)
      throw Error("render_part: order has the wrong size");
    d.rank = static_cast<int>(std::find(order.begin(), order.end(), rank) - order.begin());
    if (d.rank == ranks) throw Error("render_part: rank missing from the order");
  }
  constexpr int kTotalSteps = 256;  // over the whole volume; each slab takes its share
  d.steps = std::max(1, (kTotalSteps + ranks - 1) / ranks);
  return d;
}

Image render_part(const Scene& scene, std::int64_t width, std::int64_t height, int rank, int ranks,
                  const std::vector<int>& order) {
  if (width <= 0 || height <= 0)
    throw Error("image size must be positive, got " + std::to_string(width) + "x" +
                std::to_string(height));
  const SceneData d = scene_data(scene, rank, ranks, order);
  Image img(ImageDesc{width, height, ColorFormat::rgba32f, scene.mode == Mode::z});
  const Camera cam = make_camera(width, height);
  const bool spheres = scene.mode == Mode::z;
  for (std::int64_t y = 0; y < height; ++y)
    for (std::int64_t x = 0; x < width; ++x) {
      const Fragment f = spheres ? sphere_fragment(d, cam, x, y) : slab_fragment(d, cam, x, y);
      if (!f.hit) continue;
      const std::int64_t i = y * width + x;
      img.set(i, {f.r, f.g, f.b, f.a});
      if (spheres) img.set_depth(i, f.depth);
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
