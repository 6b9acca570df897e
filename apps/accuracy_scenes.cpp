#include "apps/accuracy_scenes.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "runtime/error.hpp"
#include "runtime/names.hpp"

namespace numacomp::apps {

namespace {

// splitmix64: identical on every platform (std:: distributions are implementation-defined), so
// every rank regenerates exactly the pixels another rank rendered.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

struct Rng {
  std::uint64_t s;
  std::uint64_t next() { return s = mix(s); }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double in(double lo, double hi) { return lo + (hi - lo) * uniform(); }
};

// Pixel centre in [-1, 1] (left to right, top to bottom).
double coord(std::int64_t i, std::int64_t n) {
  return (2.0 * static_cast<double>(i) + 1.0) / static_cast<double>(n) - 1.0;
}

void render_random(std::uint32_t seed, int rank, std::int64_t w, std::int64_t y0, std::int64_t y1,
                   Rgba32f* out) {
  for (std::int64_t y = y0; y < y1; ++y)
    for (std::int64_t x = 0; x < w; ++x) {
      const std::uint64_t i = static_cast<std::uint64_t>(y * w + x);
      Rng rng{mix(mix(seed ^ 0x5eedull) ^ (static_cast<std::uint64_t>(rank) << 40) ^ i)};
      const float a = static_cast<float>(rng.uniform());
      Rgba32f& p = out[(y - y0) * w + x];
      p.r = a * static_cast<float>(rng.uniform());
      p.g = a * static_cast<float>(rng.uniform());
      p.b = a * static_cast<float>(rng.uniform());
      p.a = a;
    }
}

struct VolumeBlob {
  double cx, cy, cz, sxy, sz, density;
  std::array<double, 3> color;
};
constexpr int kBlobs = 5;
constexpr double kHaze = 0.05;  // optical depth of the haze through the whole volume
constexpr std::array<double, 3> kHazeColor = {0.55, 0.6, 0.7};

std::array<VolumeBlob, kBlobs> volume_blobs(std::uint32_t seed) {
  Rng rng{mix(seed ^ 0xb10bull)};
  std::array<VolumeBlob, kBlobs> b{};
  for (VolumeBlob& v : b) {
    v.cx = rng.in(-0.6, 0.6);
    v.cy = rng.in(-0.6, 0.6);
    v.cz = rng.in(0.2, 0.8);
    v.sxy = rng.in(0.1, 0.25);
    v.sz = rng.in(0.12, 0.25);
    // Peak optical depth through the centre, tau = density * sz * sqrt(2 pi), in [0.5, 2.5].
    v.density = rng.in(0.5, 2.5) / (v.sz * std::sqrt(2.0 * M_PI));
    for (double& c : v.color) c = rng.in(0.2, 1.0);
  }
  return b;
}

void render_volume(std::uint32_t seed, int rank, int ranks, std::int64_t w, std::int64_t h,
                   std::int64_t y0, std::int64_t y1, Rgba32f* out) {
  const auto blobs = volume_blobs(seed);
  const int s0 = static_cast<int>(static_cast<std::int64_t>(rank) * kVolumeSlices / ranks);
  const int s1 = static_cast<int>(static_cast<std::int64_t>(rank + 1) * kVolumeSlices / ranks);
  const double dz = 1.0 / kVolumeSlices;
  // Per slice of this rank's slab and blob: density * z profile * thickness. Separable density
  // (xy profile times z profile) keeps a pixel at one exp per blob plus a few multiplies a slice.
  std::vector<std::array<double, kBlobs>> gz(static_cast<std::size_t>(std::max(s1 - s0, 0)));
  for (int s = s0; s < s1; ++s) {
    const double z = (s + 0.5) * dz;
    for (int b = 0; b < kBlobs; ++b) {
      const double d = (z - blobs[b].cz) / blobs[b].sz;
      gz[static_cast<std::size_t>(s - s0)][static_cast<std::size_t>(b)] =
          blobs[b].density * std::exp(-0.5 * d * d) * dz;
    }
  }
  for (std::int64_t y = y0; y < y1; ++y) {
    const double py = coord(y, h);
    for (std::int64_t x = 0; x < w; ++x) {
      const double px = coord(x, w);
      std::array<double, kBlobs> gxy{};
      for (int b = 0; b < kBlobs; ++b) {
        const double dx = px - blobs[b].cx, dy = py - blobs[b].cy;
        gxy[static_cast<std::size_t>(b)] =
            std::exp(-0.5 * (dx * dx + dy * dy) / (blobs[b].sxy * blobs[b].sxy));
      }
      // Thin slices: opacity = density * thickness (first order; it is at most about 0.1 here),
      // emission weighted by each blob's share of the density; front to back in double.
      double c[3] = {0, 0, 0}, a = 0, t = 1;
      for (const auto& g : gz) {
        double sa = kHaze * dz,
               sc[3] = {sa * kHazeColor[0], sa * kHazeColor[1], sa * kHazeColor[2]};
        for (int b = 0; b < kBlobs; ++b) {
          const double k = gxy[static_cast<std::size_t>(b)] * g[static_cast<std::size_t>(b)];
          sa += k;
          for (int ch = 0; ch < 3; ++ch) sc[ch] += k * blobs[b].color[static_cast<std::size_t>(ch)];
        }
        sa = std::min(sa, 1.0);
        for (int ch = 0; ch < 3; ++ch) c[ch] += t * sc[ch];
        a += t * sa;
        t *= 1.0 - sa;
      }
      Rgba32f& p = out[(y - y0) * w + x];
      p = {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]),
           static_cast<float>(a)};
      // Rounding each channel on its own could put a colour one float ulp above alpha.
      p.r = std::min(p.r, p.a);
      p.g = std::min(p.g, p.a);
      p.b = std::min(p.b, p.a);
    }
  }
}

struct MeshSphere {
  double cx, cy, cz, r;
  std::array<double, 3> albedo;
};

std::vector<MeshSphere> mesh_spheres(std::uint32_t seed) {
  Rng rng{mix(seed ^ 0x5fe7ull)};
  std::vector<MeshSphere> s(kMeshSpheres);
  for (MeshSphere& m : s) {
    m.cx = rng.in(-0.9, 0.9);
    m.cy = rng.in(-0.9, 0.9);
    m.cz = rng.in(0.3, 0.7);
    m.r = rng.in(0.06, 0.22);
    for (double& c : m.albedo) c = rng.in(0.1, 1.0);
  }
  return s;
}

void render_mesh(std::uint32_t seed, int rank, int ranks, std::int64_t w, std::int64_t h,
                 std::int64_t y0, std::int64_t y1, Rgba32f* out, float* depth) {
  std::vector<MeshSphere> mine;
  const std::vector<MeshSphere> all = mesh_spheres(seed);
  for (std::size_t i = 0; i < all.size(); ++i)
    if (static_cast<int>(i % static_cast<std::size_t>(ranks)) == rank) mine.push_back(all[i]);
  // Light from the upper left, towards the scene (the eye looks along +z).
  const double ln = std::sqrt(0.4 * 0.4 + 0.5 * 0.5 + 0.75 * 0.75);
  const double lx = -0.4 / ln, ly = -0.5 / ln, lz = -0.75 / ln;
  std::vector<const MeshSphere*> row;
  for (std::int64_t y = y0; y < y1; ++y) {
    const double py = coord(y, h);
    row.clear();
    for (const MeshSphere& m : mine)
      if (std::abs(py - m.cy) < m.r) row.push_back(&m);
    for (std::int64_t x = 0; x < w; ++x) {
      const double px = coord(x, w);
      const std::int64_t o = (y - y0) * w + x;
      out[o] = {0, 0, 0, 0};
      depth[o] = kEmptyDepth;
      double best = kEmptyDepth;
      for (const MeshSphere* m : row) {
        const double dx = px - m->cx, dy = py - m->cy, d2 = dx * dx + dy * dy;
        if (d2 >= m->r * m->r) continue;
        const double dzs = std::sqrt(m->r * m->r - d2), z = m->cz - dzs;
        if (z >= best) continue;
        best = z;
        const double shade = 0.15 + 0.85 * std::max(0.0, (dx * lx + dy * ly - dzs * lz) / m->r);
        out[o] = {static_cast<float>(m->albedo[0] * shade),
                  static_cast<float>(m->albedo[1] * shade),
                  static_cast<float>(m->albedo[2] * shade), 1.0f};
        depth[o] = static_cast<float>(z);
      }
    }
  }
}

}  // namespace

NUMACOMP_ENUM_NAMES(AccuracyScene, parse_accuracy_scene, "accuracy scene", "random", "volume",
                    "mesh")

Mode scene_mode(AccuracyScene s) {
  return s == AccuracyScene::mesh ? Mode::z : Mode::over;
}

std::string scene_description(AccuracyScene s) {
  switch (s) {
    case AccuracyScene::random:
      return "over: random translucent pixels, alpha uniform in [0,1]";
    case AccuracyScene::volume:
      return "over: emission-absorption volume, " + std::to_string(kVolumeSlices) +
             " thin slices over all ranks";
    case AccuracyScene::mesh:
      return "z: " + std::to_string(kMeshSpheres) + " opaque shaded spheres with depth";
  }
  return "";
}

Image render_accuracy_band(AccuracyScene scene, std::uint32_t seed, int rank, int ranks,
                           std::int64_t width, std::int64_t height, std::int64_t y0,
                           std::int64_t y1) {
  if (width <= 0 || height <= 0)
    throw Error("image size must be positive, got " + std::to_string(width) + "x" +
                std::to_string(height));
  if (y0 < 0 || y1 > height || y0 > y1) throw Error("render_accuracy_band: rows out of range");
  if (ranks < 1 || rank < 0 || rank >= ranks) throw Error("render_accuracy_band: bad rank");
  const Mode mode = scene_mode(scene);
  Image img(ImageDesc{width, y1 - y0, ColorFormat::rgba32f, mode == Mode::z});
  auto* out = img.view().pixels<Rgba32f>();
  switch (scene) {
    case AccuracyScene::random:
      render_random(seed, rank, width, y0, y1, out);
      break;
    case AccuracyScene::volume:
      render_volume(seed, rank, ranks, width, height, y0, y1, out);
      break;
    case AccuracyScene::mesh:
      render_mesh(seed, rank, ranks, width, height, y0, y1, out, img.view().depth());
      break;
  }
  return img;
}

}  // namespace numacomp::apps
