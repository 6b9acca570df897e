// The scenes of `numacomp bench --accuracy`. Each is a pure function of (seed, rank, ranks, pixel),
// so any rank can regenerate any other rank's partial image one band of rows at a time: the
// float64 reference of a large composite is then computed band by band, without ever holding
// every rank's image (an 8192x8192 rgba32f part is 1 GiB).
//
//  - random: over mode; every pixel of every rank translucent, alpha uniform in [0, 1], colour =
//    alpha * uniform. The generic case: rounding errors of every size, no structure.
//  - volume: over mode; an emission-absorption volume of a few Gaussian blobs over a faint haze,
//    cut along the view axis into kVolumeSlices thin slices (opacity density * thickness, at most
//    a few percent each); rank r holds the slices of slab r and hands over their composite. Many
//    pixels have alpha of a few 1/255 or less: where rgba8 loses most, relative to the signal.
//  - mesh: z mode; opaque shaded spheres (what a rasteriser hands over for closed meshes), sphere
//    i belonging to rank i mod P, with depth; background empty. The only error is input rounding.
// Visibility order for over mode is rank order (rank 0 holds the slab nearest the eye).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp::apps {

enum class AccuracyScene : std::uint8_t { random, volume, mesh };
std::string_view to_string(AccuracyScene s);
AccuracyScene parse_accuracy_scene(std::string_view s);  // throws Error for unknown names
Mode scene_mode(AccuracyScene s);
std::string scene_description(AccuracyScene s);

inline constexpr int kVolumeSlices = 128;  // thin slices of the whole volume, over all ranks
inline constexpr int kMeshSpheres = 48;

// Rows [y0, y1) of rank `rank`'s partial image (of `ranks`) of a width x height frame: rgba32f,
// valid premultiplied colour, depth in z mode (+infinity where empty). Throws Error for bad sizes.
Image render_accuracy_band(AccuracyScene scene, std::uint32_t seed, int rank, int ranks,
                           std::int64_t width, std::int64_t height, std::int64_t y0,
                           std::int64_t y1);
inline Image render_accuracy_part(AccuracyScene scene, std::uint32_t seed, int rank, int ranks,
                                  std::int64_t width, std::int64_t height) {
  return render_accuracy_band(scene, seed, rank, ranks, width, height, 0, height);
}

}  // namespace numacomp::apps
