// The demo renderer's scenes and the benchmark's synthetic images. A scene is plain data computed
// from a seed, so every rank builds the same scene and renders only its share of it (sort-last):
//
//  - z mode: opaque shaded spheres; sphere i belongs to rank i % P. Each rank's partial image has
//    colour and depth (distance from the eye) where its spheres are, empty elsewhere.
//  - over mode: a translucent emission-absorption volume of Gaussian blobs, cut along the view axis
//    into P slabs; the slab at visibility position i (0 = nearest the eye) belongs to rank
//    order[i]. Each partial image is premultiplied colour without depth, and compositing the slabs
//    front to back with `over` in that order gives the whole volume.
//
// Colours are display-encoded (gamma 1/2.2 applied by the renderer), so they can go to a PNG as
// they are.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp::apps {

struct Vec3 {
  double x = 0, y = 0, z = 0;
};

struct Sphere {
  Vec3 center;
  double radius = 0;
  Vec3 color;  // linear reflectance in [0, 1]
};

struct Blob {
  Vec3 center;
  double sigma = 0;    // Gaussian width
  double density = 0;  // peak extinction per unit length
  Vec3 color;          // emitted colour (linear)
};

struct Scene {
  Mode mode = Mode::z;
  std::vector<Sphere> spheres;              // z mode
  std::vector<Blob> blobs;                  // over mode
  double slab_near = 1.6, slab_far = -1.6;  // world z range of the volume, near the eye first
  std::string describe() const;             // e.g. "40 spheres"
};

// The camera is fixed: eye on the +z axis looking at the origin, 40 degree vertical field of view.
// `objects` = 0 picks the default count (40 spheres, 14 blobs).
Scene make_scene(Mode mode, int objects, std::uint32_t seed);

// Rank `rank`'s partial image of `scene` at width x height, rgba32f, with depth in z mode. `order`
// is the visibility order (front to back; empty = rank order), which decides the slab in over mode.
Image render_part(const Scene& scene, std::int64_t width, std::int64_t height, int rank, int ranks,
                  const std::vector<int>& order);

// Where a synthetic partial image's active pixels lie.
enum class Pattern {
  rows,    // one contiguous run of rows (wrapping around) at a rank-dependent offset
  rects,   // four rectangles at rank-dependent places (a renderer's objects), together `active`
  random,  // each pixel independently with probability `active` (the run-length worst case)
};
Pattern parse_pattern(std::string_view s);  // "rows" | "rects" | "random"

// A synthetic partial image for benchmarks: about active * width * height active pixels laid out
// by `pattern` (rows: exactly round(active * width * height)), placed per rank so ranks overlap
// only partly; pseudo-random premultiplied colour, alpha in [0.25, 1] (1 in z and depth mode),
// depth in [1, 2) in z and depth mode. rgba32f, with a depth plane in z and depth mode (depth mode
// composites that alone). Deterministic in (seed, rank).
Image synthetic_part(std::int64_t width, std::int64_t height, Mode mode, double active, int rank,
                     int ranks, std::uint32_t seed, Pattern pattern = Pattern::rows);

}  // namespace numacomp::apps
