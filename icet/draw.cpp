// icetCompositeImage and icetDrawFrame: IceT's frame, one tile after another, each tile on a
// numacomp::Compositor whose root is the tile's display rank.
//
// A frame runs in these steps:
//   1. local: read the state and arguments, project the geometry bounds onto the global viewport
//      (the union of the tiles) and find the tiles they overlap. Nothing here communicates.
//   2. agree (unless the last frame's outcome stands, see "frames on a standing agreement"): one
//      MPI_Allreduce tells every rank whether any rank failed step 1 (all then raise
//      the same error and return the null image, nobody blocks in a Compositor), whether the
//      ranks define the same tiles, and whether any rank lacks a Compositor for some tile because
//      the tiles or the options changed (all then rebuild the cache together: one Compositor per
//      distinct tile size and display rank).
//   3. per tile, in tile order (IceT's sequential strategy: every rank takes part in every tile;
//      a grid of pre-rendered tiles, or tiles of one size drawn into one framebuffer, are one
//      collective instead, see "the display in one collective" and "tiles drawn as one stack"):
//      render it (draw callback, with IceT's tile or floating-viewport projection) or cut it out
//      of the pre-rendered global-viewport buffers, stage this rank's part of it, and composite
//      it with Compositor::composite, the only compositing code. A rank whose geometry misses
//      the tile renders nothing and passes an empty valid region.
//   4. local, on the tile's display rank: turn numacomp's result into IceT's.
//
// IceT's conventions and their numacomp equivalents:
//   * Tiles. A pre-rendered buffer is the size of the global viewport, as in IceT; tile pixel
//     (x, y) is buffer pixel (x + tile x - global x, y + tile y - global y). A tile whose rows are
//     whole buffer rows (it spans the global viewport's width) is passed in place, others are
//     copied out, only their valid region. Rendered tiles are read from the render buffer the
//     same way.
//   * Rows. IceT buffers run bottom to top, numacomp images top to bottom. Compositing is per
//     pixel, so an IceT buffer is handed over as it is: numacomp composites the vertically
//     mirrored image, and its result, read in the same order, is IceT's. No flip copy is needed,
//     a valid pixels viewport (x, y from the bottom) is the numacomp Rect with the same numbers,
//     and a pixel range left on a rank (ICET_COLLECT_IMAGES off) is IceT's valid pixel range.
//   * Valid pixels. Pixels outside the valid pixels viewport and the projected bounds are passed
//     as outside the Compositor's valid region, which never reads them; RGBA colour is passed in
//     place, without a copy.
//   * Empty pixels. IceT's z-buffer mode treats depth >= 1 (the far plane) as no fragment;
//     the Compositor's far_depth of 1 does the same while it loads (depth is passed in place like
//     colour, or copied with it into a window). The result's empty pixels (depth +infinity)
//     become IceT's background colour and depth 1. Blend mode composites on transparent black, as
//     IceT does.
//   * Background. Blend mode blends the true background under the result at the end when
//     ICET_CORRECT_COLORED_BACKGROUND is on and the background is not black, as IceT does.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

#include "icet/context.hpp"
#include "runtime/error.hpp"
#include "runtime/operators.hpp"

namespace numacomp::icet {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A viewport x, y, width, height with y counted from the bottom, as IceT's.
struct Viewport {
  std::int64_t x = 0, y = 0, w = 0, h = 0;
  bool empty() const { return w <= 0 || h <= 0; }
};

Viewport intersect(const Viewport& a, const Viewport& b) {
  const std::int64_t x0 = std::max(a.x, b.x), y0 = std::max(a.y, b.y);
  const std::int64_t x1 = std::min(a.x + a.w, b.x + b.w), y1 = std::min(a.y + a.h, b.y + b.h);
  if (x1 <= x0 || y1 <= y0) return {x0, y0, 0, 0};
  return {x0, y0, x1 - x0, y1 - y0};
}

// Column-major 4x4 matrices, as IceT's (element row r, column c at c * 4 + r).
using Matrix = std::array<double, 16>;
Matrix multiply(const Matrix& a, const Matrix& b) {
  Matrix m{};
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[k * 4 + r] * b[c * 4 + k];
      m[c * 4 + r] = s;
    }
  return m;
}

void use_matrices(Context& c, const IceTDouble* projection, const IceTDouble* modelview) {
  Matrix identity{};
  for (int i = 0; i < 4; ++i) identity[i * 5] = 1;
  c.projection = projection ? Matrix{} : identity;
  c.modelview = modelview ? Matrix{} : identity;
  if (projection) std::copy(projection, projection + 16, c.projection.begin());
  if (modelview) std::copy(modelview, modelview + 16, c.modelview.begin());
  if (projection && !modelview)
    raise_warning(ICET_INVALID_VALUE,
                  "drawing with a projection matrix but no modelview matrix; using identity");
  if (modelview && !projection)
    raise_warning(ICET_INVALID_VALUE,
                  "drawing with a modelview matrix but no projection matrix; using identity");
  if ((!projection || !modelview) && !c.bounds.empty()) {
    raise_warning(ICET_INVALID_VALUE,
                  "geometry bounds were given (icetBoundingBox or icetBoundingVertices) but not "
                  "the projection matrices; clearing the bounds (call icetBoundingVertices(0, "
                  "ICET_VOID, 0, 0, NULL) to avoid this warning)");
    c.bounds.clear();
  }
}

std::uint8_t to_byte_as_icet(float v) {
  // IceT packs the background word with (IceTUByte)(255 * v), truncating.
  if (!(v > 0.0f)) return 0;
  return v >= 1.0f ? 255 : static_cast<std::uint8_t>(255.0f * v);
}

IceTInt word_of(const std::array<float, 4>& color) {
  std::uint8_t b[4];
  for (int i = 0; i < 4; ++i) b[i] = to_byte_as_icet(color[static_cast<std::size_t>(i)]);
  IceTInt w;
  std::memcpy(&w, b, 4);
  return w;
}

void use_background(Context& c, const IceTFloat* background) {
  std::array<float, 4> bg{};
  if (background) std::copy(background, background + 4, bg.begin());
  c.true_background = bg;
  c.true_background_word = word_of(bg);
  if (c.composite_mode == ICET_COMPOSITE_MODE_BLEND) {
    // Blending adds every image's background, so composite on black and correct at the end.
    c.background = {0, 0, 0, 0};
    c.background_word = 0;
    c.need_background_correction =
        c.true_background_word != 0 && c.is_enabled(ICET_CORRECT_COLORED_BACKGROUND);
  } else {
    c.background = bg;
    c.background_word = c.true_background_word;
    c.need_background_correction = false;
  }
}

// IceT's drawFindContainedViewport: the screen region (global viewport coordinates) and depth
// range the bounding vertices project to, with vertices behind the near plane replaced by the
// intersections of their edges with it.
void project_bounds(Context& c, const Viewport& global) {
  if (c.bounds.empty()) {
    c.contained_viewport = {static_cast<IceTInt>(global.x), static_cast<IceTInt>(global.y),
                            static_cast<IceTInt>(global.w), static_cast<IceTInt>(global.h)};
    c.near_depth = -1;
    c.far_depth = 1;
    return;
  }
  Matrix viewport{};  // normalised device x, y to viewport pixels; z/w kept
  viewport[0] = static_cast<double>(global.w);
  viewport[5] = static_cast<double>(global.h);
  viewport[10] = 2;
  viewport[12] = static_cast<double>(global.w + 2 * global.x);
  viewport[13] = static_cast<double>(global.h + 2 * global.y);
  viewport[15] = 2;
  const Matrix total = multiply(viewport, multiply(c.projection, c.modelview));
  const std::size_t n = c.bounds.size() / 3;
  std::vector<std::array<double, 4>> v(n);
  for (std::size_t i = 0; i < n; ++i)
    for (int r = 0; r < 4; ++r)
      v[i][static_cast<std::size_t>(r)] = total[0 * 4 + r] * c.bounds[3 * i] +
                                          total[1 * 4 + r] * c.bounds[3 * i + 1] +
                                          total[2 * 4 + r] * c.bounds[3 * i + 2] + total[3 * 4 + r];
  double left = static_cast<double>(global.x + global.w), right = static_cast<double>(global.x);
  double bottom = static_cast<double>(global.y + global.h), top = static_cast<double>(global.y);
  double znear = 1, zfar = -1;
  auto include = [&](double x, double y) {
    left = std::min(left, x);
    right = std::max(right, x);
    bottom = std::min(bottom, y);
    top = std::max(top, y);
  };
  for (std::size_t i = 0; i < n; ++i) {
    const auto& p = v[i];
    if (p[2] + p[3] >= 0) {  // in front of the near plane (z/w >= -1, safe for w = 0)
      const double inv = 1 / p[3];
      include(p[0] * inv, p[1] * inv);
      znear = std::min(znear, p[2] * inv);
      zfar = std::max(zfar, p[2] * inv);
    } else {
      for (std::size_t j = 0; j < n; ++j) {
        const auto& q = v[j];
        if (q[2] + q[3] < 0) continue;
        const double s = (q[2] + q[3]) / (q[2] - p[2] + q[3] - p[3]);
        const double inv = 1 / ((p[3] - q[3]) * s + q[3]);
        include(((p[0] - q[0]) * s + q[0]) * inv, ((p[1] - q[1]) * s + q[1]) * inv);
        znear = -1;
      }
    }
  }
  left = std::max(std::floor(left), static_cast<double>(global.x));
  right = std::min(std::ceil(right), static_cast<double>(global.x + global.w));
  bottom = std::max(std::floor(bottom), static_cast<double>(global.y));
  top = std::min(std::ceil(top), static_cast<double>(global.y + global.h));
  c.near_depth = std::max(znear, -1.0);
  c.far_depth = std::min(zfar, 1.0);
  c.contained_viewport = {static_cast<IceTInt>(left), static_cast<IceTInt>(bottom),
                          static_cast<IceTInt>(right - left), static_cast<IceTInt>(top - bottom)};
}

Viewport contained_of(const Context& c) {
  return {c.contained_viewport[0], c.contained_viewport[1], c.contained_viewport[2],
          c.contained_viewport[3]};
}

Viewport viewport_of(const Tile& t) {
  return {t.x, t.y, t.width, t.height};
}

// IceT's drawDetermineContainedTiles: narrows the contained viewport to the valid pixels
// viewport of a pre-rendered image (buffer coordinates: origin at the buffer's lower-left pixel,
// which is the global viewport's) and marks the tiles it overlaps with its depth range in view.
void find_contained_tiles(Context& c, const Viewport& global, const IceTInt* valid_pixels) {
  c.rendered_viewport.clear();
  if (valid_pixels) {
    c.rendered_viewport.assign(valid_pixels, valid_pixels + 4);
    const Viewport contained =
        intersect(contained_of(c), Viewport{global.x + valid_pixels[0], global.y + valid_pixels[1],
                                            valid_pixels[2], valid_pixels[3]});
    c.contained_viewport = {static_cast<IceTInt>(contained.x), static_cast<IceTInt>(contained.y),
                            static_cast<IceTInt>(contained.w), static_cast<IceTInt>(contained.h)};
  }
  const bool in_depth = c.near_depth <= 1 && c.far_depth >= -1;
  const Viewport contained = contained_of(c);
  c.contained_tiles.assign(c.tiles.size(), 0);
  for (std::size_t i = 0; i < c.tiles.size(); ++i)
    c.contained_tiles[i] = in_depth && !intersect(contained, viewport_of(c.tiles[i])).empty();
}

// The pixels of tile i this rank contributes, relative to the tile (empty if none).
Viewport tile_region(const Context& c, std::size_t i) {
  if (!c.contained_tiles[i]) return {0, 0, 0, 0};
  const Tile& t = c.tiles[i];
  const Viewport in_tile = intersect(contained_of(c), viewport_of(t));
  return {in_tile.x - t.x, in_tile.y - t.y, in_tile.w, in_tile.h};
}

// What one frame composites, decided from the state alone. Every tile is composited with the
// same options but the root, its display rank.
struct FrameSetup {
  Display display;
  Viewport global;
  std::int64_t max_pixels = 0;   // of the largest tile
  bool z = true;                 // z-buffer mode (else blend)
  bool result_depth = false;     // the result image carries depth
  bool collect = true;           // gather on the display rank (else leave the result distributed)
  bool fill_background = false;  // z mode: empty result pixels get a non-zero background colour
  CompositeOptions opts;         // root: that of the tile composited
};

// The tile's pixels: on its display rank with ICET_COLLECT_IMAGES, else a piece on every rank.
bool holds_result(const Context& c, const FrameSetup& f, const Tile& t) {
  return !f.collect || c.rank == t.display_rank;
}

FrameSetup setup_frame(Context& c) {
  if (c.tiles.empty())
    fail(ICET_INVALID_OPERATION, "no tile is defined; call icetAddTile before compositing");
  FrameSetup f;
  f.display = display_of(c.tiles, c.rank);
  f.global = {f.display.x, f.display.y, f.display.width, f.display.height};
  for (const Tile& t : c.tiles)
    f.max_pixels = std::max(f.max_pixels, static_cast<std::int64_t>(t.width) * t.height);
  f.z = c.composite_mode == ICET_COMPOSITE_MODE_Z_BUFFER;
  const bool has_color = c.color_format != ICET_IMAGE_COLOR_NONE;
  const bool has_depth = c.depth_format == ICET_IMAGE_DEPTH_FLOAT;
  if (!has_color && !has_depth)
    fail(ICET_INVALID_OPERATION,
         "both the color and the depth format are NONE: nothing to composite");
  if (f.z && !has_depth)
    fail(ICET_INVALID_OPERATION,
         "cannot use the z-buffer composite mode with no depth buffer (depth format NONE)");
  if (!f.z) {
    if (c.color_format == ICET_IMAGE_COLOR_NONE || c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT)
      fail(ICET_INVALID_OPERATION,
           "blend composite mode needs a color format with alpha (RGBA ubyte or RGBA float)");
    if (has_depth)
      raise_warning(ICET_INVALID_VALUE,
                    "Z buffer ignored during blend composite operation. Output z buffer "
                    "meaningless.");
  }
  // With ICET_COMPOSITE_ONE_BUFFER (the default) only the colour comes back, as in IceT.
  f.result_depth = has_depth && (!has_color || !c.is_enabled(ICET_COMPOSITE_ONE_BUFFER));
  f.collect = c.is_enabled(ICET_COLLECT_IMAGES);

  const Schedule s = resolve_schedule(c);
  // Depth alone travels for ICET_IMAGE_COLOR_NONE (numacomp's depth mode).
  f.opts.mode = !f.z ? Mode::over : has_color ? Mode::z : Mode::depth;
  f.opts.precision =
      c.color_format == ICET_IMAGE_COLOR_RGBA_UBYTE || c.color_format == ICET_IMAGE_COLOR_NONE
          ? ColorFormat::rgba8
          : ColorFormat::rgba32f;
  f.opts.strategy = s.strategy;
  // Unordered compositing (ICET_ORDERED_COMPOSITE off) uses rank order, rank 0 in front.
  if (c.is_enabled(ICET_ORDERED_COMPOSITE))
    f.opts.order.assign(c.composite_order.begin(), c.composite_order.end());
  else
    f.opts.order = identity_order(c.size);
  // IceT always sends active pixels only (run-length encoded); numacomp's sparse encoding does
  // the same and falls back to dense pieces where that is smaller.
  f.opts.encoding = Encoding::sparse;
  f.opts.far_depth = 1.0f;  // IceT's far plane: depth >= 1 is no fragment
  // IceT's ICET_INTERLACE_IMAGES (on by default) balances sparse images by interleaving them
  // before compositing; numacomp deals rows round-robin for the same reason. A distributed
  // result must stay one contiguous range (ICET_VALID_PIXELS_OFFSET/NUM), so not without gather.
  f.opts.interleave = f.collect && c.is_enabled(ICET_INTERLACE_IMAGES);
  // RGB_FLOAT colour has no alpha: opaque fragments, whose colour travels as RGB.
  f.opts.opaque = c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT;
  f.opts.gather = f.collect;
  // The display rank's result lives in the Compositor's exposed memory, where every rank that
  // maps it writes its own part at once (CompositeOptions::lend_result); IceT's result image is
  // valid until the next frame, which is as long as that buffer holds it.
  f.opts.lend_result = f.collect;
  return f;
}

CompositeOptions tile_options(const FrameSetup& f, const Tile& t) {
  CompositeOptions o = f.opts;
  o.root = t.display_rank;
  return o;
}

// Whether a Compositor's options `o` composite as the frame's `want` do, leaving out what a cache
// fixes per Compositor (root, interleave, parts, row order). No copy of them: this runs for every
// tile of every frame, which must not allocate.
bool same_frame_options(const CompositeOptions& o, const CompositeOptions& want) {
  return o.mode == want.mode && o.precision == want.precision &&
         o.strategy.kind == want.strategy.kind && o.strategy.k == want.strategy.k &&
         o.order == want.order && o.gather == want.gather && o.encoding == want.encoding &&
         o.opaque == want.opaque && o.lend_result == want.lend_result;
}

// Whether `comp` composites tile t with the frame's options.
bool compositor_matches(const Compositor& comp, const Tile& t, const CompositeOptions& want) {
  const CompositeOptions& o = comp.options();
  const ImageDesc d = comp.working_desc();
  return d.width == t.width && d.height == t.height && o.root == t.display_rank &&
         o.interleave == want.interleave && same_frame_options(o, want);
}

// Points every tile at a cached Compositor that fits it; false if some tile has none.
bool assign_compositors(Context& c, const FrameSetup& f) {
  c.tile_compositor.assign(c.tiles.size(), 0);
  for (std::size_t i = 0; i < c.tiles.size(); ++i) {
    std::size_t k = 0;
    while (k < c.compositors.size() && !compositor_matches(*c.compositors[k], c.tiles[i], f.opts))
      ++k;
    if (k == c.compositors.size()) return false;
    c.tile_compositor[i] = k;
  }
  return true;
}

// A digest of the tile layout, equal on ranks that define the same tiles.
std::uint32_t layout_digest(const Context& c) {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&](std::int64_t v) {
    h ^= static_cast<std::uint64_t>(v);
    h *= 1099511628211ull;
  };
  mix(static_cast<std::int64_t>(c.tiles.size()));
  for (const Tile& t : c.tiles)
    for (std::int64_t v : {std::int64_t{t.x}, std::int64_t{t.y}, std::int64_t{t.width},
                           std::int64_t{t.height}, std::int64_t{t.display_rank}})
      mix(v);
  return static_cast<std::uint32_t>(h ^ (h >> 32)) & 0x3FFFFFFFu;
}

// Collective over the context's communicator. Every rank passes its local error (code
// ICET_NO_ERROR for none), whether it needs new Compositors and the digest of its tiles. If any
// rank failed, every rank throws the error of the lowest failing rank; if the ranks define
// different tiles (which would have them composite different sequences of tiles), every rank
// throws ICET_INVALID_VALUE; otherwise returns whether any rank needs new Compositors. One
// MPI_Allreduce when nobody failed.
// `display` (optional), in: how this rank can composite the display in one collective (0: it
// cannot, else a DisplayKind) and whether its display Compositor is current; out: the kind when
// every rank has the same one (else 0), and whether every rank's Compositor is current.
bool agree_frame(const Context& c, IceTEnum code, const std::string& message, bool rebuild,
                 std::uint32_t digest = 0, int* display = nullptr) {
  const int d = static_cast<int>(digest);
  int mine[7] = {code != ICET_NO_ERROR ? c.rank : c.size,
                 rebuild ? 0 : 1,
                 d,
                 -d,
                 display ? display[0] : 0,
                 display ? -display[0] : 0,
                 display && display[1] ? 1 : 0};
  int all[7] = {0, 0, 0, 0, 0, 0, 0};
  if (c.host_max) {  // the minimum as the maximum of the negated values
    for (int i = 0; i < 7; ++i) all[i] = -mine[i];
    c.host_max->max(all);
    for (int& v : all) v = -v;
  } else {
    MPI_Allreduce(mine, all, 7, MPI_INT, MPI_MIN, c.mpi);
  }
  if (all[0] == c.size) {
    if (all[2] != -all[3])
      throw IcetError(ICET_INVALID_VALUE,
                      "the processes define different tiles (icetAddTile must be called with the "
                      "same arguments, in the same order, on every process)");
    if (display) {
      display[0] = all[4] == -all[5] ? all[4] : 0;
      display[1] = all[6] != 0;
    }
    return all[1] == 0;
  }
  const int first = all[0];
  unsigned header[2] = {code, static_cast<unsigned>(message.size())};
  MPI_Bcast(header, 2, MPI_UNSIGNED, first, c.mpi);
  std::string text = c.rank == first ? message : std::string(header[1], ' ');
  MPI_Bcast(text.data(), static_cast<int>(header[1]), MPI_CHAR, first, c.mpi);
  throw IcetError(header[0], c.size == 1 ? text : "rank " + std::to_string(first) + ": " + text);
}

// Collective: replaces the cached Compositors with one per distinct (tile size, display rank),
// built in tile order, the same on every rank. Each construction ends with an agreement, so a
// failure after a constructor's own agreement on some ranks cannot leave others waiting in the
// next constructor.
void build_compositors(Context& c, const FrameSetup& f) {
  c.compositors.clear();
  c.tile_compositor.assign(c.tiles.size(), 0);
  for (std::size_t i = 0; i < c.tiles.size(); ++i) {
    const Tile& t = c.tiles[i];
    std::size_t k = 0;
    while (k < c.compositors.size() && !compositor_matches(*c.compositors[k], t, f.opts)) ++k;
    if (k == c.compositors.size()) {
      const CompositeOptions want = tile_options(f, t);
      std::string err;
      IceTEnum err_code = ICET_NO_ERROR;
      try {
        c.compositors.push_back(std::make_unique<Compositor>(c.mpi, t.width, t.height, want));
        debug("numacomp schedule " + want.strategy.to_string() + " for " + std::to_string(c.size) +
              " processes, " + std::to_string(t.width) + "x" + std::to_string(t.height) +
              " tiles displayed by rank " + std::to_string(t.display_rank));
      } catch (const std::exception& e) {
        err = e.what();
        err_code = code_of(e);
      }
      agree_frame(c, err_code, err, false);
    }
    c.tile_compositor[i] = k;
  }
}

struct FrameInput {
  // Pre-rendered (icetCompositeImage): the buffers and optional valid pixels viewport.
  bool pre_rendered = false;
  const IceTVoid* color = nullptr;
  const IceTVoid* depth = nullptr;
  const IceTInt* valid_pixels = nullptr;
};

// --- the display in one collective ------------------------------------------------------------
//
// Tiles that form a grid of columns of one width w, covering the global viewport exactly, are
// composited in one collective instead of one after another: the global viewport's buffers, W
// pixels wide, are read as an image of w-pixel rows, W / w of them per buffer row (the same
// memory, in order), and each tile is a band of those rows (CompositeOptions::row_order), a
// result part gathered onto its display rank (CompositeOptions::parts). Every rank takes part in
// every tile, as in the sequential strategy, and each tile's pixels are blended in the same order
// and by the same schedule as when composited alone, so the results are the same bytes; the
// schedule runs once for the display instead of once per tile.

// The number of columns of such a grid, or 0 when the tiles form none (or there is one tile).
std::int64_t grid_columns(const Context& c, const FrameSetup& f) {
  if (c.tiles.size() < 2) return 0;
  const std::int64_t w = c.tiles[0].width;
  if (w <= 0 || f.global.w % w != 0) return 0;
  std::int64_t area = 0;
  for (const Tile& t : c.tiles) {
    if (t.width != w || (t.x - f.global.x) % w != 0) return 0;
    area += w * t.height;
  }
  // Tiles inside the global viewport (their bounding box) that do not overlap and whose areas add
  // up to it cover it exactly.
  if (area != f.global.w * f.global.h) return 0;
  for (std::size_t i = 0; i < c.tiles.size(); ++i)
    for (std::size_t j = i + 1; j < c.tiles.size(); ++j)
      if (!intersect(viewport_of(c.tiles[i]), viewport_of(c.tiles[j])).empty()) return 0;
  return f.global.w / w;
}

// This rank's valid region in the display image of `columns` columns, when it is one rectangle
// there: none, or the contained viewport when it spans the display's width (or there is one
// column).
std::optional<Rect> display_valid(const Context& c, const FrameSetup& f, std::int64_t columns) {
  if (std::none_of(c.contained_tiles.begin(), c.contained_tiles.end(), [](char t) { return t; }))
    return Rect{};
  const Viewport v = intersect(contained_of(c), f.global);
  const std::int64_t w = f.global.w / columns;
  if (columns == 1) return Rect{v.x - f.global.x, v.y - f.global.y, v.w, v.h};
  if (v.x != f.global.x || v.w != f.global.w) return std::nullopt;
  return Rect{0, (v.y - f.global.y) * columns, w, v.h * columns};
}

// This rank's valid region in the display image when it can composite the frame as one display
// (pre-rendered RGBA buffers, results collected, a grid of tiles and a valid region that is one
// rectangle there), else none.
std::optional<Rect> display_region(const Context& c, const FrameSetup& f, const FrameInput& in,
                                   std::int64_t columns) {
  const bool rgba = c.color_format == ICET_IMAGE_COLOR_RGBA_UBYTE ||
                    c.color_format == ICET_IMAGE_COLOR_RGBA_FLOAT;
  if (!in.pre_rendered || !f.collect || !rgba || columns <= 0) return std::nullopt;
  return display_valid(c, f, columns);
}

// How a display is composited in one collective: a grid of columns of the pre-rendered buffers
// (above), or a stack of tiles drawn into one framebuffer (below).
enum DisplayKind : int { kNoDisplay = 0, kGrid = 1, kStack = 2 };

// Whether the display Compositor was built as `kind` for tiles of digest `digest`, a working
// image of width x height, and the frame's options.
bool display_matches(const Context& c, const FrameSetup& f, int kind, std::int64_t width,
                     std::int64_t height, std::uint32_t digest) {
  if (!c.display_compositor || c.display_digest != digest || c.display_kind != kind) return false;
  const ImageDesc d = c.display_compositor->working_desc();
  return d.width == width && d.height == height &&
         same_frame_options(c.display_compositor->options(), f.opts);
}

// Collective: the display Compositor of `kind` for the frame's tiles (of digest `digest`): a
// working image of width x height whose working rows (row_order: the image rows they hold) are
// dealt to the tiles in tile order, each tile a result part on its display rank.
void build_display_compositor(Context& c, const FrameSetup& f, int kind, std::int64_t width,
                              std::int64_t height, std::vector<std::int64_t> row_order,
                              std::uint32_t digest) {
  c.display_compositor.reset();
  c.display_kind = kNoDisplay;
  CompositeOptions o = f.opts;
  o.interleave = false;  // the parts are bands of rows; the results do not depend on it
  o.root = c.tiles[0].display_rank;
  o.row_order = std::move(row_order);
  for (const Tile& t : c.tiles) o.parts.push_back({t.height, t.display_rank});
  std::string err;
  IceTEnum err_code = ICET_NO_ERROR;
  try {
    c.display_compositor = std::make_unique<Compositor>(c.mpi, width, height, o);
    c.display_digest = digest;
    c.display_kind = kind;
    debug("numacomp schedule " + o.strategy.to_string() + " for " + std::to_string(c.size) +
          " processes, " + std::to_string(c.tiles.size()) + " tiles of width " +
          std::to_string(width) + (kind == kStack ? " drawn into one framebuffer" : "") +
          " composited as one display");
  } catch (const std::exception& e) {
    err = e.what();
    err_code = code_of(e);
  }
  agree_frame(c, err_code, err, false);
}

// The grid's display Compositor: tile rows gathered from the buffers read as w-pixel rows.
void build_grid_compositor(Context& c, const FrameSetup& f, std::int64_t columns,
                           std::uint32_t digest) {
  const std::int64_t w = f.global.w / columns;
  std::vector<std::int64_t> row_order;
  row_order.reserve(static_cast<std::size_t>(f.global.h * columns));
  for (const Tile& t : c.tiles) {
    const std::int64_t column = (t.x - f.global.x) / w;
    for (std::int64_t j = 0; j < t.height; ++j)
      row_order.push_back((t.y - f.global.y + j) * columns + column);
  }
  build_display_compositor(c, f, kGrid, w, f.global.h * columns, std::move(row_order), digest);
}

// Source pixels of one tile: tile pixel (x, y) at index origin + y * stride + x of buffers of
// `pixels` pixels. Only the pixels of the tile's region are read.
struct Source {
  const std::byte* color = nullptr;
  const float* depth = nullptr;
  std::int64_t stride = 0;
  std::int64_t origin = 0;
  std::int64_t pixels = 0;
};

// This rank's input for Compositor::composite: the image and its valid region.
struct Staged {
  ConstImageView input;
  Rect valid;
};

// RGBA colour goes to the Compositor in place, as a full-size image whose rows lie at the
// buffer's pitch (a tile narrower than the buffer is read where it lies); RGB colour, or a tile
// that does not lie whole in the buffer, has its valid region copied out as a window, depth too.
Staged stage_input(Context& c, const FrameSetup& f, const Tile& t, const Source& src,
                   const Viewport& region) {
  const std::int64_t w = t.width, h = t.height;
  const IceTEnum cf = c.color_format;
  const bool has_depth = f.opts.mode != Mode::over;
  Staged s;
  if (!region.empty()) s.valid = Rect{region.x, region.y, region.w, region.h};
  const bool in_place = src.stride >= w && cf != ICET_IMAGE_COLOR_RGB_FLOAT && src.origin >= 0 &&
                        (h == 0 || src.origin + (h - 1) * src.stride + w <= src.pixels);
  const std::size_t in_bpp = color_pixel_bytes(cf);
  // Destination of tile pixel (x, y): full-size (in place) or windowed.
  const std::int64_t dw = in_place ? w : region.w;
  const std::int64_t dy = in_place ? 0 : region.y;
  // Depth at or beyond IceT's far plane is background: the Compositor's far_depth (1) says so, so
  // depth whose rows are the tile's rows is read in place too.
  const float* depth = nullptr;
  if (has_depth && in_place) {
    depth = src.depth + src.origin;
  } else if (has_depth) {
    for (std::int64_t y = region.y; y < region.y + region.h; ++y) {
      const float* in = src.depth + (src.origin + y * src.stride + region.x);
      float* out = c.in_depth.data() + (y - dy) * dw;
      std::copy(in, in + region.w, out);
    }
    depth = c.in_depth.data();
  }
  const void* color = nullptr;
  if (cf != ICET_IMAGE_COLOR_NONE) {
    if (in_place) {
      color = src.color + static_cast<std::size_t>(src.origin) * in_bpp;
    } else {
      const std::size_t out_bpp = bytes_per_pixel(f.opts.precision);
      const float one = 1.0f;  // IceT's RGB colour is opaque
      for (std::int64_t y = region.y; y < region.y + region.h; ++y) {
        const std::byte* in =
            src.color + static_cast<std::size_t>(src.origin + y * src.stride + region.x) * in_bpp;
        std::byte* out = c.in_color.data() + static_cast<std::size_t>((y - dy) * dw) * out_bpp;
        if (cf != ICET_IMAGE_COLOR_RGB_FLOAT) {
          std::memcpy(out, in, static_cast<std::size_t>(region.w) * in_bpp);
          continue;
        }
        for (std::int64_t x = 0; x < region.w; ++x, in += in_bpp, out += out_bpp) {
          std::memcpy(out, in, in_bpp);
          std::memcpy(out + 12, &one, 4);
        }
      }
      color = c.in_color.data();
    }
  }
  // In place: h rows at the buffer's pitch (the Compositor reads the first w pixels of each).
  const ImageDesc d{in_place ? src.stride : region.w, in_place ? h : region.h, f.opts.precision,
                    has_depth};
  s.input = ConstImageView(d, color, depth);
  return s;
}

// Allocates (or reuses) every buffer the frame needs, before the agreement, so that running out
// of memory is an error all ranks see. Staging holds one tile at a time, the result the displayed
// tile (or, without ICET_COLLECT_IMAGES, a piece of any tile).
void reserve_buffers(Context& c, const FrameSetup& f, bool render) {
  const std::size_t n = static_cast<std::size_t>(f.max_pixels);
  const std::size_t work_bpp = bytes_per_pixel(f.opts.precision);
  bool windowed = render || c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT;
  for (const Tile& t : c.tiles) windowed = windowed || t.width != f.global.w;
  c.in_color.resize(windowed && c.color_format != ICET_IMAGE_COLOR_NONE ? n * work_bpp : 0);
  c.in_depth.resize(windowed && f.opts.mode != Mode::over ? n : 0);
  std::size_t result = 0;
  if (!f.collect) {
    result = n;
  } else if (f.display.displayed >= 0) {
    const Tile& t = c.tiles[static_cast<std::size_t>(f.display.displayed)];
    result = static_cast<std::size_t>(t.width) * static_cast<std::size_t>(t.height);
  }
  // Gathered results land in the Compositor's lent result (its working format, and depth in z
  // and depth mode); only RGB float colour and blend mode's depth (all 1) need buffers here.
  const bool lent = f.collect;
  const bool rgb = c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT;
  c.out_rgba.resize(rgb && !lent ? result * work_bpp : 0);
  c.result_color.resize(!lent || rgb ? result * color_pixel_bytes(c.color_format) : 0);
  c.result_depth.resize(
      (f.result_depth || f.fill_background) && (!lent || f.opts.mode == Mode::over) ? result : 0);
  if (render) {
    const std::size_t pn =
        static_cast<std::size_t>(c.physical_width) * static_cast<std::size_t>(c.physical_height);
    c.render_color.resize(pn * color_pixel_bytes(c.color_format));
    c.render_depth.resize(c.depth_format == ICET_IMAGE_DEPTH_FLOAT ? pn : 0);
  }
}

// Turns numacomp's result over `range` (pixel indices) of tile t, composited into `out` (colour
// in the working format, depth where the frame needs it), into IceT's result image.
void finish_result(Context& c, const FrameSetup& f, const Tile& t, Range range,
                   const ImageView& out) {
  const IceTEnum cf = c.color_format;
  // Blend mode has no depth plane in `out`; IceT's result depth is then all 1 (below).
  float* const depth = out.depth() ? out.depth() : c.result_depth.data();
  if (f.z && out.depth()) {
    // Empty pixels (no fragment anywhere) take the far plane and the background colour. Masks,
    // not branches: which pixels are empty is data, and mispredicted branches cost more than the
    // stores. Active depths are below 1 (staging kept only those), so min(z, 1) maps exactly the
    // empty +infinity to the far plane.
    float* __restrict z = out.depth();
    const std::int64_t b = range.begin, e = range.end;
    if (f.fill_background) {
      const bool ubyte = cf == ICET_IMAGE_COLOR_RGBA_UBYTE;
      std::uint32_t bg[4];
      std::memcpy(bg, ubyte ? static_cast<const void*>(&c.background_word) : c.background.data(),
                  ubyte ? 4 : 16);
      // Colour as 32-bit words: one per pixel (RGBA8) or four (RGBA32F).
      const int words = ubyte ? 1 : 4;
      auto* __restrict px = reinterpret_cast<std::uint32_t*>(out.color());
      for (std::int64_t i = b; i < e; ++i) {
        const std::uint32_t m = 0u - static_cast<std::uint32_t>(z[i] == kEmptyDepth);
        for (int w = 0; w < words; ++w) px[words * i + w] = (px[words * i + w] & ~m) | (bg[w] & m);
      }
    }
    for (std::int64_t i = b; i < e; ++i) z[i] = std::min(z[i], 1.0f);
  }
  if (!f.z && f.result_depth)  // IceT warned: blend mode has no meaningful depth
    std::fill(depth + range.begin, depth + range.end, 1.0f);
  std::byte* colour = out.color();
  if (cf == ICET_IMAGE_COLOR_RGB_FLOAT) {
    for (std::int64_t i = range.begin; i < range.end; ++i)
      std::memcpy(c.result_color.data() + 12 * i, out.color() + 16 * i, 12);
    colour = c.result_color.data();
  }
  if (c.need_background_correction) {
    if (cf == ICET_IMAGE_COLOR_RGBA_UBYTE) {
      Rgba8 bg;
      std::memcpy(&bg, &c.true_background_word, 4);
      auto* px = reinterpret_cast<Rgba8*>(colour);
      for (std::int64_t i = range.begin; i < range.end; ++i) px[i] = over(px[i], bg);
    } else {
      const Rgba32f bg{c.true_background[0], c.true_background[1], c.true_background[2],
                       c.true_background[3]};
      auto* px = reinterpret_cast<Rgba32f*>(colour);
      for (std::int64_t i = range.begin; i < range.end; ++i) px[i] = over(px[i], bg);
    }
  }
  c.result.color_format = cf;
  c.result.depth_format = f.result_depth ? ICET_IMAGE_DEPTH_FLOAT : ICET_IMAGE_DEPTH_NONE;
  c.result.width = t.width;
  c.result.height = t.height;
  c.result.color = cf == ICET_IMAGE_COLOR_NONE ? nullptr : colour;
  c.result.depth = f.result_depth ? depth : nullptr;
}

// Marks the context as drawing for the duration of a frame, whatever way the frame ends.
class DrawingScope {
 public:
  explicit DrawingScope(Context& c) : c_(c) { c_.is_drawing = true; }
  ~DrawingScope() { c_.is_drawing = false; }
  DrawingScope(const DrawingScope&) = delete;
  DrawingScope& operator=(const DrawingScope&) = delete;

 private:
  Context& c_;
};

// Whether the render image can be a Compositor's working image of tile t: exactly the tile's size,
// colour in the working format (RGBA ubyte or float, or none in depth mode) and depth only where
// the working image has it (not in blend mode).
bool renders_as_working(const Context& c, const FrameSetup& f, const Tile& t) {
  const bool colour_fits = c.color_format == ICET_IMAGE_COLOR_RGBA_UBYTE ||
                           c.color_format == ICET_IMAGE_COLOR_RGBA_FLOAT ||
                           (c.color_format == ICET_IMAGE_COLOR_NONE && f.opts.mode == Mode::depth);
  const bool depth_fits = f.opts.mode == Mode::over ? c.depth_format == ICET_IMAGE_DEPTH_NONE
                                                    : c.depth_format == ICET_IMAGE_DEPTH_FLOAT;
  return colour_fits && depth_fits && c.physical_width == t.width && c.physical_height == t.height;
}

// Whether the draw callback can draw tile t into its Compositor's lent framebuffer (the working
// image, in the memory peers read): renders_as_working, and its rows in image order (no
// interlacing). The Compositor reads only the tile's valid region of it, as it reads a render
// buffer; what the callback draws elsewhere is ignored either way.
bool lends_framebuffer(const Context& c, const FrameSetup& f, const Tile& t) {
  return !f.opts.interleave && renders_as_working(c, f, t);
}

// Whether IceT renders tile i through the floating viewport: the tile does not hold all of the
// contained viewport, which fits the physical render window.
bool uses_floating(const Context& c, std::size_t i) {
  const Viewport contained = contained_of(c), tile = viewport_of(c.tiles[i]);
  const bool inside = contained.x >= tile.x && contained.y >= tile.y &&
                      contained.x + contained.w <= tile.x + tile.w &&
                      contained.y + contained.h <= tile.y + tile.h;
  return c.contained_tiles[i] && !inside && c.is_enabled(ICET_FLOATING_VIEWPORT) &&
         contained.w <= c.physical_width && contained.h <= c.physical_height;
}

// IceT's renderTile: calls the draw callback for tile i, as IceT chooses among its cases, and
// returns where the tile's pixels are in the render buffer. `floating` tells whether the render
// buffer holds this frame's floating viewport (rendered once, read for every tile it covers).
// With `band` (a render window of the tile's size, for a tile not rendered through the floating
// viewport), the tile is drawn into it.
Source render_tile(Context& c, const FrameSetup& f, std::size_t i, bool& floating,
                   const ImageView* band = nullptr) {
  const Tile& t = c.tiles[i];
  const Viewport contained = contained_of(c), tile = viewport_of(t);
  const Viewport region = tile_region(c, i);
  const std::int64_t pw = c.physical_width, ph = c.physical_height;
  Source src{c.render_color.data(), c.render_depth.empty() ? nullptr : c.render_depth.data(), pw, 0,
             pw * ph};
  Matrix projection;
  IceTInt readback[4] = {0, 0, 0, 0};
  if (uses_floating(c, i)) {
    // The floating viewport: the physical render window placed at the contained viewport's
    // lower-left corner of the display, rendered once for all the tiles it covers.
    src.origin = (tile.y - contained.y) * pw + (tile.x - contained.x);
    if (floating) return src;
    c.rendered_viewport = {static_cast<IceTInt>(contained.x), static_cast<IceTInt>(contained.y),
                           static_cast<IceTInt>(pw), static_cast<IceTInt>(ph)};
    projection =
        multiply(viewport_projection(f.display, contained.x, contained.y, pw, ph), c.projection);
    readback[2] = static_cast<IceTInt>(contained.w);
    readback[3] = static_cast<IceTInt>(contained.h);
    floating = true;
  } else {
    // The tile's projection: the tile fills the lower-left corner of the physical render window
    // (which may be larger than it).
    if (!c.contained_tiles[i] && !c.is_enabled(ICET_RENDER_EMPTY_IMAGES)) return src;
    Matrix fit{};
    const double sx = static_cast<double>(t.width) / static_cast<double>(pw);
    const double sy = static_cast<double>(t.height) / static_cast<double>(ph);
    fit[0] = sx;
    fit[5] = sy;
    fit[10] = 1;
    fit[12] = sx - 1;
    fit[13] = sy - 1;
    fit[15] = 1;
    projection = multiply(fit, multiply(tile_projection(f.display, t), c.projection));
    c.rendered_viewport = {t.x, t.y, t.width, t.height};
    readback[0] = static_cast<IceTInt>(region.x);
    readback[1] = static_cast<IceTInt>(region.y);
    readback[2] = static_cast<IceTInt>(region.w);
    readback[3] = static_cast<IceTInt>(region.h);
    floating = false;  // the render buffer is overwritten
  }
  c.render.color_format = c.color_format;
  c.render.depth_format = c.depth_format;
  c.render.width = c.physical_width;
  c.render.height = c.physical_height;
  c.render.color = c.render_color.empty() ? nullptr : c.render_color.data();
  c.render.depth = c.render_depth.empty() ? nullptr : c.render_depth.data();
  if (!floating && (band || lends_framebuffer(c, f, t))) {
    // The tile is drawn straight into the working image of its Compositor, which then only
    // checks it where it lies.
    const ImageView fb = band ? *band : c.compositors[c.tile_compositor[i]]->framebuffer();
    c.render.color = fb.color();
    c.render.depth = fb.depth();
    src = Source{fb.color(), fb.depth(), pw, 0, pw * ph};
  }
  const auto tr = Clock::now();
  c.draw_callback(projection.data(), c.modelview.data(), c.background.data(), readback,
                  make_image(&c.render));
  c.timing.render += seconds_since(tr);
  return src;
}

// --- frames on a standing agreement ------------------------------------------------------------
//
// The frame's agreement (agree_frame) costs every rank a turn on the cores, which for small frames
// among oversubscribed ranks is up to a third of the frame. Where it would only repeat the last
// frame's outcome it is skipped: after a frame whose Compositors all succeeded, every rank keeps
// that outcome (Context::agreed), and in the next frame a rank whose own part of the agreement is
// what it was then (no local error, the same tiles, its own display kind, the same Compositors
// missing or current, the last frame finished here) goes straight to compositing: if every rank's
// part is unchanged, the agreement would give the same outcome. A rank where something changed
// cannot know whether the others changed too, so it takes part in the first collective the others
// are in, the first Compositor of the standing outcome, with Compositor::abstain: that frame fails
// on every rank with kStateChanged (or with a real error of a lower rank, reported as usual), every
// rank drops the standing outcome, agrees as in a frame without one, and composites again. Whether
// an outcome stands is the same on every rank: it is set only right after a Compositor call
// succeeded (on every rank) and dropped only where every rank agrees again. In a frame that is
// composited again, a rank that was on the standing outcome has already drawn (icetDrawFrame) the
// tiles before its first Compositor call, and draws them again.

constexpr const char* kStateChanged =
    "the IceT state or a frame argument changed on this process since the last frame";

bool state_changed(const std::exception& e) {
  return std::strstr(e.what(), kStateChanged) != nullptr;
}

// After a Compositor call of the frame succeeded: `next` stands, with its first Compositor set
// here and dirty until the frame ends.
void stand(Context& c, Context::Agreed next) {
  next.first = next.kind != kNoDisplay ? c.display_compositor.get()
                                       : c.compositors[c.tile_compositor[0]].get();
  next.dirty = true;
  c.agreed = next;
}

// Composites the display Compositor's frame from `input` (valid region `valid`) and, on a display
// rank, turns its tile's part of the lent result into IceT's result image.
void composite_parts(Context& c, const FrameSetup& f, const ConstImageView& input,
                     const Rect& valid, const Context::Agreed& next, IceTImage& image) {
  Compositor& comp = *c.display_compositor;
  const bool has_depth = f.opts.mode != Mode::over;
  const IceTInt shown = f.display.displayed;
  ImageView out;
  if (shown >= 0) {
    const Tile& t = c.tiles[static_cast<std::size_t>(shown)];
    const bool want_depth = has_depth && (f.result_depth || f.fill_background);
    const ImageView lent = comp.result_buffer();
    out = ImageView(ImageDesc{t.width, t.height, f.opts.precision, want_depth}, lent.color(),
                    want_depth ? lent.depth() : nullptr);
  }
  const FrameStats st = comp.composite(input, out, valid);
  stand(c, next);
  c.timing.blend += st.composite_ms / 1000;
  c.timing.collect += st.gather_ms / 1000;
  c.timing.bytes_sent += st.bytes_sent;
  if (shown < 0) return;
  const Tile& t = c.tiles[static_cast<std::size_t>(shown)];
  const std::int64_t pixels = static_cast<std::int64_t>(t.width) * t.height;
  finish_result(c, f, t, Range{0, pixels}, out);
  c.valid_tile = pixels == 0 ? -1 : shown;
  c.valid_offset = 0;
  c.valid_num = static_cast<IceTInt>(pixels);
  image = make_image(&c.result);
}

// The frame as one display (see above): every rank's buffers read in place, each tile's result
// on its display rank, in the display Compositor's lent result.
void composite_display(Context& c, const FrameSetup& f, const FrameInput& in, std::int64_t columns,
                       const Rect& valid, const Context::Agreed& next, IceTImage& image) {
  const std::int64_t w = f.global.w / columns, rows = f.global.h * columns;
  const bool has_depth = f.opts.mode != Mode::over;
  const ConstImageView input(ImageDesc{w, rows, f.opts.precision, has_depth},
                             static_cast<const std::byte*>(in.color),
                             has_depth ? static_cast<const float*>(in.depth) : nullptr);
  composite_parts(c, f, input, valid, next, image);
}

// --- tiles drawn as one stack -------------------------------------------------------------------
//
// icetDrawFrame renders every tile with its own projection. When the tiles have one size w x h and
// the physical render window is that size, tile i is drawn straight into band i of one
// Compositor's framebuffer (w pixels wide, h rows a tile, in tile order), and the tiles are
// composited in one collective, each band a result part gathered onto the tile's display rank:
// the same bytes as one tile after another, with one schedule for all of them. A tile drawn
// through the floating viewport (rendered once for several tiles) is not: such frames composite
// tile after tile.

// Whether this rank can draw the frame's tiles as a stack.
bool stack_fits(const Context& c, const FrameSetup& f) {
  if (c.tiles.size() < 2 || !f.collect) return false;
  const Tile& first = c.tiles[0];
  for (const Tile& t : c.tiles)
    if (t.width != first.width || t.height != first.height) return false;
  if (!renders_as_working(c, f, first)) return false;
  for (std::size_t i = 0; i < c.tiles.size(); ++i)
    if (uses_floating(c, i)) return false;
  return true;
}

// This rank's valid region of the stack: the smallest rectangle that holds its region of every
// tile (empty when its geometry misses them all).
Rect stack_valid(const Context& c) {
  const std::int64_t h = c.tiles[0].height;
  std::int64_t x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  bool any = false;
  for (std::size_t i = 0; i < c.tiles.size(); ++i) {
    const Viewport r = tile_region(c, i);
    if (r.empty()) continue;
    const std::int64_t top = static_cast<std::int64_t>(i) * h + r.y;
    x0 = any ? std::min(x0, r.x) : r.x;
    x1 = any ? std::max(x1, r.x + r.w) : r.x + r.w;
    y0 = any ? std::min(y0, top) : top;
    y1 = any ? std::max(y1, top + r.h) : top + r.h;
    any = true;
  }
  return any ? Rect{x0, y0, x1 - x0, y1 - y0} : Rect{};
}

// Clears the pixels of `valid` in the stack `fb` that lie outside this rank's region of their
// tile (IceT reads only a tile's readback viewport; the callback may have drawn elsewhere, or not
// at all): colour 0, depth at the far plane.
void clear_outside_regions(const Context& c, const ImageView& fb, const Rect& valid) {
  const std::int64_t w = fb.desc().width, h = c.tiles[0].height;
  const std::size_t bpp = fb.color() ? bytes_per_pixel(fb.desc().color) : 0;
  auto clear = [&](std::int64_t row, std::int64_t b, std::int64_t e) {
    if (e <= b) return;
    const std::int64_t at = row * w + b;
    if (fb.color())
      std::memset(fb.color() + static_cast<std::size_t>(at) * bpp, 0,
                  static_cast<std::size_t>(e - b) * bpp);
    if (fb.depth()) std::fill_n(fb.depth() + at, e - b, 1.0f);
  };
  const std::int64_t x0 = valid.x, x1 = valid.x + valid.w;
  for (std::int64_t row = valid.y; row < valid.y + valid.h; ++row) {
    const std::size_t i = static_cast<std::size_t>(row / h);
    const Viewport r = tile_region(c, i);
    const std::int64_t y = row % h;
    if (r.empty() || y < r.y || y >= r.y + r.h) {
      clear(row, x0, x1);
      continue;
    }
    clear(row, x0, r.x);
    clear(row, r.x + r.w, x1);
  }
}

// Draws every tile into its band of the display Compositor's framebuffer and composites them.
void composite_stack(Context& c, const FrameSetup& f, const Rect& valid,
                     const Context::Agreed& next, IceTImage& image) {
  const ImageView fb = c.display_compositor->framebuffer();
  const std::int64_t w = c.tiles[0].width, h = c.tiles[0].height;
  const std::size_t bpp = fb.color() ? bytes_per_pixel(fb.desc().color) : 0;
  bool floating = false;
  for (std::size_t i = 0; i < c.tiles.size(); ++i) {
    const std::int64_t at = static_cast<std::int64_t>(i) * w * h;
    const ImageView band(ImageDesc{w, h, fb.desc().color, fb.desc().depth},
                         fb.color() ? fb.color() + static_cast<std::size_t>(at) * bpp : nullptr,
                         fb.depth() ? fb.depth() + at : nullptr);
    render_tile(c, f, i, floating, &band);
  }
  const auto tb = Clock::now();
  clear_outside_regions(c, fb, valid);
  c.timing.buffer_read += seconds_since(tb);
  composite_parts(c, f, ConstImageView(fb), valid, next, image);
}

// Steps 2 and 3 of a frame (the top of the file): the agreement unless `standing`, then the
// compositing. `part`: this rank's part of the agreement besides its error (`code`, `message`).
IceTImage composite_frame(Context& c, const FrameSetup& f, const FrameInput& in, bool standing,
                          IceTEnum code, const std::string& message, const Context::FramePart& part,
                          std::int64_t columns, const std::optional<Rect>& region,
                          std::int64_t width, std::int64_t height) {
  if (!c.host_max_made) {  // collective: every rank reaches this point of its first frame
    c.host_max = HostMax::create(c.mpi, Config::environment().virtual_hosts, 7);
    c.host_max_made = true;
  }
  bool rebuild = false;
  // The agreement's outcome: the display kind every rank composites (kNoDisplay unless all have
  // the same) and whether every rank's display Compositor is current; on a standing agreement,
  // the last frame's (with its Compositors built).
  int display[2] = {part.kind, part.display_current};
  if (standing) {
    display[0] = c.agreed.kind;
    display[1] = 1;
  } else {
    c.agreed = {};  // every rank agrees here: none stands until a Compositor call succeeds
    rebuild = agree_frame(c, code, message, part.stale, part.digest, display);
  }
  // What stands once a Compositor call succeeded: this rank's part of the agreement as the next
  // frame brings it if nothing changes, the builds below done.
  const bool builds_display = display[0] != kNoDisplay && !display[1];
  Context::Agreed next;  // its first Compositor and dirty flag are stand()'s
  next.part = {part.digest, part.kind, part.stale && !(display[0] == kNoDisplay && rebuild),
               part.display_current || builds_display};
  next.kind = display[0];
  IceTImage image = icetImageNull();
  if (display[0] != kNoDisplay) {
    if (display[0] == kGrid) {
      if (builds_display) build_grid_compositor(c, f, columns, part.digest);
      composite_display(c, f, in, columns, *region, next, image);
    } else {
      if (builds_display) build_display_compositor(c, f, kStack, width, height, {}, part.digest);
      composite_stack(c, f, *region, next, image);
    }
    return image;
  }
  if (rebuild) build_compositors(c, f);

  // 3. Composite the tiles one after another, each among all ranks: render (draw callback) or
  // cut out this rank's part of the tile, stage it, composite it onto the tile's display rank.
  // The result holder asks for depth when IceT returns it or when empty pixels need the
  // background colour (numacomp gives them colour 0).
  const std::int64_t gw = f.global.w;
  bool floating = false;
  for (std::size_t i = 0; i < c.tiles.size(); ++i) {
    const Tile& t = c.tiles[i];
    const Viewport region = tile_region(c, i);
    Source src;
    if (in.pre_rendered) {
      // The buffers are the global viewport's; the tile sits at its offset in them.
      src = {static_cast<const std::byte*>(in.color), static_cast<const float*>(in.depth), gw,
             (t.y - f.global.y) * gw + (t.x - f.global.x), gw * f.global.h};
    } else {
      src = render_tile(c, f, i, floating);
    }
    const auto tb = Clock::now();
    const Staged staged = stage_input(c, f, t, src, region);
    c.timing.buffer_read += seconds_since(tb);

    const bool holds = holds_result(c, f, t);
    Compositor& comp = *c.compositors[c.tile_compositor[i]];
    ImageView out;
    if (holds) {
      const bool want_depth = f.opts.mode != Mode::over && (f.result_depth || f.fill_background);
      // Gathered: into the Compositor's lent result (RGBA in the working format; RGB float is
      // composited as RGBA and narrowed by finish_result).
      const ImageView lent = f.collect ? comp.result_buffer() : ImageView{};
      std::byte* colour = c.color_format == ICET_IMAGE_COLOR_NONE        ? nullptr
                          : f.collect                                    ? lent.color()
                          : c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? c.out_rgba.data()
                                                                         : c.result_color.data();
      float* depth = !want_depth ? nullptr : f.collect ? lent.depth() : c.result_depth.data();
      out = ImageView(ImageDesc{t.width, t.height, f.opts.precision, want_depth}, colour, depth);
    }
    const FrameStats st = comp.composite(staged.input, out, staged.valid);
    stand(c, next);
    c.timing.blend += st.composite_ms / 1000;
    c.timing.collect += st.gather_ms / 1000;
    c.timing.bytes_sent += st.bytes_sent;

    // 4. IceT's result: the displayed tile, or without ICET_COLLECT_IMAGES this rank's piece of
    // the last tile (IceT's sequential strategy keeps the piece of each tile in turn).
    const bool last = i + 1 == c.tiles.size();
    if (holds && (f.collect || last)) {
      const std::int64_t pixels = static_cast<std::int64_t>(t.width) * t.height;
      const Range range = f.collect ? Range{0, pixels} : comp.owned();
      finish_result(c, f, t, range, out);
      c.valid_tile = range.empty() ? -1 : static_cast<IceTInt>(i);
      c.valid_offset = static_cast<IceTInt>(range.begin);
      c.valid_num = static_cast<IceTInt>(range.size());
      image = make_image(&c.result);
    }
  }
  return image;
}

IceTImage draw_frame(const FrameInput& in, const IceTDouble* projection,
                     const IceTDouble* modelview, const IceTFloat* background) {
  Context& c = require_current();
  if (c.is_drawing)
    fail(ICET_INVALID_OPERATION,
         "recursive frame draw detected (icetDrawFrame or "
         "icetCompositeImage called from a draw callback)");
  const auto t0 = Clock::now();
  DrawingScope drawing(c);
  c.timing = Timing{};
  c.valid_tile = -1;
  c.valid_offset = c.valid_num = 0;
  c.pre_rendered = in.pre_rendered;
  ++c.frame_count;

  // 1. Local work; a failure is recorded, not thrown, until every rank knows about it.
  FrameSetup f;
  IceTEnum code = ICET_NO_ERROR;
  std::string message;
  try {
    f = setup_frame(c);
    use_matrices(c, projection, modelview);
    use_background(c, background);
    if (f.opts.mode == Mode::z) {
      const std::array<float, 4>& b = c.background;
      f.fill_background = c.color_format == ICET_IMAGE_COLOR_RGBA_UBYTE
                              ? c.background_word != 0
                              : (b[0] != 0 || b[1] != 0 || b[2] != 0 || b[3] != 0);
    }
    if (!in.pre_rendered) {
      if (c.draw_callback == nullptr)
        fail(ICET_INVALID_OPERATION, "drawing function not set; call icetDrawCallback");
      if (c.physical_width < f.display.max_width || c.physical_height < f.display.max_height)
        fail(ICET_INVALID_VALUE, "physical render size " + std::to_string(c.physical_width) + "x" +
                                     std::to_string(c.physical_height) +
                                     " is smaller than the largest tile (" +
                                     std::to_string(f.display.max_width) + "x" +
                                     std::to_string(f.display.max_height) + ")");
    } else {
      if (c.color_format != ICET_IMAGE_COLOR_NONE && in.color == nullptr)
        fail(ICET_INVALID_VALUE,
             "icetCompositeImage: color_buffer is NULL but the color "
             "format is not ICET_IMAGE_COLOR_NONE");
      if (f.z && in.depth == nullptr)
        fail(ICET_INVALID_VALUE,
             "icetCompositeImage: depth_buffer is NULL but z-buffer compositing needs it");
    }
    reserve_buffers(c, f, !in.pre_rendered);
    project_bounds(c, f.global);
    find_contained_tiles(c, f.global, in.valid_pixels);
  } catch (const std::exception& e) {
    code = code_of(e);
    message = e.what();
  }

  // 2. Agree on errors, the tiles, whether the display composites in one collective, and
  // rebuilding the Compositors.
  const std::uint32_t digest = layout_digest(c);
  const bool ok = code == ICET_NO_ERROR;
  const std::int64_t columns = ok ? grid_columns(c, f) : 0;
  std::optional<Rect> region = ok ? display_region(c, f, in, columns) : std::nullopt;
  int kind = region ? kGrid : kNoDisplay;
  if (ok && !region && !in.pre_rendered && stack_fits(c, f)) {
    region = stack_valid(c);
    kind = kStack;
  }
  const std::int64_t tiles = static_cast<std::int64_t>(c.tiles.size());
  const std::int64_t width = kind == kGrid    ? f.global.w / columns
                             : kind == kStack ? c.tiles[0].width
                                              : 0;
  const std::int64_t height = kind == kGrid    ? f.global.h * columns
                              : kind == kStack ? c.tiles[0].height * tiles
                                               : 0;
  const Context::FramePart part{
      digest, kind, ok && !assign_compositors(c, f),
      kind == kNoDisplay || display_matches(c, f, kind, width, height, digest)};
  // 2b. On a standing agreement (above), a rank whose part of it is unchanged composites at once;
  // one where something changed makes the frame fail on every rank, so that all agree below.
  const bool standing_here = c.agreed.first && !c.agreed.dirty && ok && part == c.agreed.part;
  bool standing = false;
  if (c.agreed.first) {
    c.agreed.dirty = true;
    if (standing_here) {
      standing = true;
    } else {
      try {
        c.agreed.first->abstain(kStateChanged);
      } catch (const std::exception& e) {
        if (!state_changed(e)) throw;  // a lower rank's own error, the frame's on every rank
      }
      c.agreed = {};
    }
  }
  for (;;) {
    try {
      IceTImage image =
          composite_frame(c, f, in, standing, code, message, part, columns, region, width, height);
      c.agreed.dirty = false;
      c.timing.total_draw = seconds_since(t0);
      c.timing.composite = c.timing.total_draw - c.timing.render - c.timing.buffer_read;
      return image;
    } catch (const std::exception& e) {
      if (!standing || !state_changed(e)) throw;
      // Another rank's state changed: every rank agrees and composites the frame again.
      standing = false;
      c.agreed = {};
      c.timing = Timing{};
    }
  }
}

}  // namespace

}  // namespace numacomp::icet

using namespace numacomp::icet;

extern "C" {

IceTImage icetDrawFrame(const IceTDouble* projection_matrix, const IceTDouble* modelview_matrix,
                        const IceTFloat* background_color) {
  return guarded(icetImageNull(), [&] {
    return draw_frame(FrameInput{}, projection_matrix, modelview_matrix, background_color);
  });
}

IceTImage icetCompositeImage(const IceTVoid* color_buffer, const IceTVoid* depth_buffer,
                             const IceTInt* valid_pixels_viewport,
                             const IceTDouble* projection_matrix,
                             const IceTDouble* modelview_matrix,
                             const IceTFloat* background_color) {
  return guarded(icetImageNull(), [&] {
    FrameInput in;
    in.pre_rendered = true;
    in.color = color_buffer;
    in.depth = depth_buffer;
    in.valid_pixels = valid_pixels_viewport;
    return draw_frame(in, projection_matrix, modelview_matrix, background_color);
  });
}

}  // extern "C"
