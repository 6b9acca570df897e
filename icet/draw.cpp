// icetCompositeImage and icetDrawFrame: IceT's single-tile frame on one numacomp::Compositor.
//
// A frame runs in four steps:
//   1. local: read the state and arguments, project the geometry bounds, render (draw callback)
//      and stage this rank's input with IceT's conventions mapped to numacomp's (below). Nothing
//      here communicates.
//   2. agree: one MPI_Allreduce tells every rank whether any rank failed step 1 (all then raise
//      the same error and return the null image, nobody blocks in the Compositor) and whether any
//      rank's Compositor is stale because its options changed (all then rebuild it together).
//   3. composite: Compositor::composite, the only compositing code.
//   4. local, on the ranks holding result pixels: turn numacomp's result into IceT's.
//
// IceT's conventions and their numacomp equivalents:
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
void project_bounds(Context& c, const Tile& t) {
  const Viewport global{t.x, t.y, t.width, t.height};
  if (c.bounds.empty()) {
    c.contained_viewport = {t.x, t.y, t.width, t.height};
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

// The pixels of the tile this rank contributes, relative to the tile (empty if none), from the
// projected bounds and, for a pre-rendered image, the valid pixels viewport (buffer coordinates:
// origin at the buffer's lower-left pixel).
Viewport contributed_region(Context& c, const Tile& t, const IceTInt* valid_pixels) {
  Viewport contained{c.contained_viewport[0], c.contained_viewport[1], c.contained_viewport[2],
                     c.contained_viewport[3]};
  c.rendered_viewport.clear();
  if (valid_pixels) {
    c.rendered_viewport.assign(valid_pixels, valid_pixels + 4);
    contained = intersect(contained, Viewport{t.x + valid_pixels[0], t.y + valid_pixels[1],
                                              valid_pixels[2], valid_pixels[3]});
    c.contained_viewport = {static_cast<IceTInt>(contained.x), static_cast<IceTInt>(contained.y),
                            static_cast<IceTInt>(contained.w), static_cast<IceTInt>(contained.h)};
  }
  const Viewport tile{t.x, t.y, t.width, t.height};
  const Viewport in_tile = intersect(contained, tile);
  c.tile_contained = c.near_depth <= 1 && c.far_depth >= -1 && !in_tile.empty();
  if (!c.tile_contained) return {0, 0, 0, 0};
  return {in_tile.x - t.x, in_tile.y - t.y, in_tile.w, in_tile.h};
}

// What one frame composites, decided from the state alone.
struct FrameSetup {
  Tile tile;
  std::int64_t pixels = 0;
  bool z = true;                 // z-buffer mode (else blend)
  bool result_depth = false;     // the result image carries depth
  bool collect = true;           // gather on the display rank (else leave the result distributed)
  bool fill_background = false;  // z mode: empty result pixels get a non-zero background colour
  CompositeOptions opts;
};

FrameSetup setup_frame(Context& c) {
  if (!c.tile)
    fail(ICET_INVALID_OPERATION, "no tile is defined; call icetAddTile before compositing");
  FrameSetup f;
  f.tile = *c.tile;
  f.pixels = static_cast<std::int64_t>(f.tile.width) * f.tile.height;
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
  f.opts.root = f.tile.display_rank;
  f.opts.gather = f.collect;
  return f;
}

bool compositor_matches(const Context& c, const FrameSetup& f) {
  if (!c.compositor) return false;
  const CompositeOptions& o = c.compositor->options();
  const ImageDesc d = c.compositor->working_desc();
  return d.width == f.tile.width && d.height == f.tile.height && o.mode == f.opts.mode &&
         o.precision == f.opts.precision && o.strategy.kind == f.opts.strategy.kind &&
         o.strategy.k == f.opts.strategy.k && o.order == f.opts.order && o.root == f.opts.root &&
         o.gather == f.opts.gather && o.encoding == f.opts.encoding &&
         o.interleave == f.opts.interleave && o.opaque == f.opts.opaque;
}

// Collective over the context's communicator. Every rank passes its local error (code
// ICET_NO_ERROR for none) and whether it needs a new Compositor. If any rank failed, every rank
// throws the error of the lowest failing rank; otherwise returns whether any rank needs a new
// Compositor. One MPI_Allreduce when nobody failed.
bool agree_frame(const Context& c, IceTEnum code, const std::string& message, bool rebuild) {
  int mine[2] = {code != ICET_NO_ERROR ? c.rank : c.size, rebuild ? 0 : 1};
  int all[2] = {0, 0};
  MPI_Allreduce(mine, all, 2, MPI_INT, MPI_MIN, c.mpi);
  if (all[0] == c.size) return all[1] == 0;
  const int first = all[0];
  unsigned header[2] = {code, static_cast<unsigned>(message.size())};
  MPI_Bcast(header, 2, MPI_UNSIGNED, first, c.mpi);
  std::string text = c.rank == first ? message : std::string(header[1], ' ');
  MPI_Bcast(text.data(), static_cast<int>(header[1]), MPI_CHAR, first, c.mpi);
  throw IcetError(header[0], c.size == 1 ? text : "rank " + std::to_string(first) + ": " + text);
}

// Source buffers: `stride` pixels per row, tile pixel (x, y) at index y * stride + x.
struct Source {
  const std::byte* color = nullptr;
  const float* depth = nullptr;
  std::int64_t stride = 0;
};

// This rank's input for Compositor::composite: the image and its valid region.
struct Staged {
  ConstImageView input;
  Rect valid;
};

// RGBA colour whose rows are the tile's rows goes to the Compositor in place, as a full-size
// image; otherwise (RGB colour, or a render buffer wider than the tile) the valid region is
// copied out as a window. Depth is always staged, and only inside the valid region.
Staged stage_input(Context& c, const FrameSetup& f, const Source& src, const Viewport& region) {
  const std::int64_t w = f.tile.width, h = f.tile.height;
  const IceTEnum cf = c.color_format;
  const bool has_depth = f.opts.mode != Mode::over;
  Staged s;
  if (!region.empty()) s.valid = Rect{region.x, region.y, region.w, region.h};
  const bool in_place = src.stride == w && cf != ICET_IMAGE_COLOR_RGB_FLOAT;
  // Destination of tile pixel (x, y): full-size (in place) or windowed.
  const std::int64_t dw = in_place ? w : region.w;
  const std::int64_t dx = in_place ? 0 : region.x, dy = in_place ? 0 : region.y;
  // Depth at or beyond IceT's far plane is background: the Compositor's far_depth (1) says so, so
  // depth whose rows are the tile's rows is read in place too.
  const float* depth = nullptr;
  if (has_depth && in_place) {
    depth = src.depth;
  } else if (has_depth) {
    for (std::int64_t y = region.y; y < region.y + region.h; ++y) {
      const float* in = src.depth + y * src.stride;
      float* out = c.in_depth.data() + (y - dy) * dw - dx;
      std::copy(in + region.x, in + region.x + region.w, out + region.x);
    }
    depth = c.in_depth.data();
  }
  const void* color = nullptr;
  if (cf != ICET_IMAGE_COLOR_NONE) {
    if (in_place) {
      color = src.color;
    } else {
      const std::size_t in_bpp = color_pixel_bytes(cf), out_bpp = bytes_per_pixel(f.opts.precision);
      const float one = 1.0f;  // IceT's RGB colour is opaque
      for (std::int64_t y = region.y; y < region.y + region.h; ++y) {
        const std::byte* in =
            src.color + static_cast<std::size_t>(y * src.stride + region.x) * in_bpp;
        std::byte* out = c.in_color.data() + static_cast<std::size_t>((y - dy) * dw) * out_bpp;
        for (std::int64_t x = 0; x < region.w; ++x, in += in_bpp, out += out_bpp) {
          std::memcpy(out, in, in_bpp);
          if (cf == ICET_IMAGE_COLOR_RGB_FLOAT) std::memcpy(out + 12, &one, 4);
        }
      }
      color = c.in_color.data();
    }
  }
  const ImageDesc d{in_place ? w : region.w, in_place ? h : region.h, f.opts.precision, has_depth};
  s.input = ConstImageView(d, color, depth);
  return s;
}

// Allocates (or reuses) every buffer the frame needs, before the agreement, so that running out
// of memory is an error all ranks see.
void reserve_buffers(Context& c, const FrameSetup& f, bool render) {
  const std::size_t n = static_cast<std::size_t>(f.pixels);
  const std::size_t work_bpp = bytes_per_pixel(f.opts.precision);
  const bool windowed = render || c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT;
  c.in_color.resize(windowed && c.color_format != ICET_IMAGE_COLOR_NONE ? n * work_bpp : 0);
  c.in_depth.resize(windowed && f.opts.mode != Mode::over ? n : 0);
  const bool holds_result = !f.collect || c.rank == f.tile.display_rank;
  c.out_rgba.resize(holds_result && c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? n * work_bpp
                                                                                 : 0);
  c.result_color.resize(holds_result ? n * color_pixel_bytes(c.color_format) : 0);
  c.result_depth.resize(holds_result && (f.result_depth || f.fill_background) ? n : 0);
  if (render) {
    const std::size_t pn =
        static_cast<std::size_t>(c.physical_width) * static_cast<std::size_t>(c.physical_height);
    c.render_color.resize(pn * color_pixel_bytes(c.color_format));
    c.render_depth.resize(c.depth_format == ICET_IMAGE_DEPTH_FLOAT ? pn : 0);
  }
}

// Turns numacomp's result over `range` (pixel indices) into IceT's result image.
void finish_result(Context& c, const FrameSetup& f, Range range) {
  const IceTEnum cf = c.color_format;
  if (f.z && !c.result_depth.empty()) {
    // Empty pixels (no fragment anywhere) take the far plane and the background colour. Masks,
    // not branches: which pixels are empty is data, and mispredicted branches cost more than the
    // stores. Active depths are below 1 (staging kept only those), so min(z, 1) maps exactly the
    // empty +infinity to the far plane.
    float* __restrict z = c.result_depth.data();
    const std::int64_t b = range.begin, e = range.end;
    if (f.fill_background) {
      const bool ubyte = cf == ICET_IMAGE_COLOR_RGBA_UBYTE;
      std::uint32_t bg[4];
      std::memcpy(bg, ubyte ? static_cast<const void*>(&c.background_word) : c.background.data(),
                  ubyte ? 4 : 16);
      // Colour as 32-bit words: one per pixel (RGBA8) or four (RGBA32F).
      const int words = ubyte ? 1 : 4;
      auto* __restrict px = reinterpret_cast<std::uint32_t*>(
          cf == ICET_IMAGE_COLOR_RGB_FLOAT ? c.out_rgba.data() : c.result_color.data());
      for (std::int64_t i = b; i < e; ++i) {
        const std::uint32_t m = 0u - static_cast<std::uint32_t>(z[i] == kEmptyDepth);
        for (int w = 0; w < words; ++w) px[words * i + w] = (px[words * i + w] & ~m) | (bg[w] & m);
      }
    }
    for (std::int64_t i = b; i < e; ++i) z[i] = std::min(z[i], 1.0f);
  }
  if (!f.z && f.result_depth)  // IceT warned: blend mode has no meaningful depth
    std::fill(c.result_depth.begin() + range.begin, c.result_depth.begin() + range.end, 1.0f);
  if (cf == ICET_IMAGE_COLOR_RGB_FLOAT)
    for (std::int64_t i = range.begin; i < range.end; ++i)
      std::memcpy(c.result_color.data() + 12 * i, c.out_rgba.data() + 16 * i, 12);
  if (c.need_background_correction) {
    if (cf == ICET_IMAGE_COLOR_RGBA_UBYTE) {
      Rgba8 bg;
      std::memcpy(&bg, &c.true_background_word, 4);
      auto* px = reinterpret_cast<Rgba8*>(c.result_color.data());
      for (std::int64_t i = range.begin; i < range.end; ++i) px[i] = over(px[i], bg);
    } else {
      const Rgba32f bg{c.true_background[0], c.true_background[1], c.true_background[2],
                       c.true_background[3]};
      auto* px = reinterpret_cast<Rgba32f*>(c.result_color.data());
      for (std::int64_t i = range.begin; i < range.end; ++i) px[i] = over(px[i], bg);
    }
  }
  c.result.color_format = cf;
  c.result.depth_format = f.result_depth ? ICET_IMAGE_DEPTH_FLOAT : ICET_IMAGE_DEPTH_NONE;
  c.result.width = f.tile.width;
  c.result.height = f.tile.height;
  c.result.color = cf == ICET_IMAGE_COLOR_NONE ? nullptr : c.result_color.data();
  c.result.depth = f.result_depth ? c.result_depth.data() : nullptr;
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

struct FrameInput {
  // Pre-rendered (icetCompositeImage): the buffers and optional valid pixels viewport.
  bool pre_rendered = false;
  const IceTVoid* color = nullptr;
  const IceTVoid* depth = nullptr;
  const IceTInt* valid_pixels = nullptr;
};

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
  Staged staged;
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
      if (c.physical_width < f.tile.width || c.physical_height < f.tile.height)
        fail(ICET_INVALID_VALUE, "physical render size " + std::to_string(c.physical_width) + "x" +
                                     std::to_string(c.physical_height) +
                                     " is smaller than the tile (" + std::to_string(f.tile.width) +
                                     "x" + std::to_string(f.tile.height) + ")");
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
    project_bounds(c, f.tile);
    const Viewport region = contributed_region(c, f.tile, in.valid_pixels);

    Source src;
    if (in.pre_rendered) {
      src = {static_cast<const std::byte*>(in.color), static_cast<const float*>(in.depth),
             f.tile.width};
    } else {
      c.render.color_format = c.color_format;
      c.render.depth_format = c.depth_format;
      c.render.width = c.physical_width;
      c.render.height = c.physical_height;
      c.render.color = c.render_color.empty() ? nullptr : c.render_color.data();
      c.render.depth = c.render_depth.empty() ? nullptr : c.render_depth.data();
      if (c.tile_contained || c.is_enabled(ICET_RENDER_EMPTY_IMAGES)) {
        // IceT's tile projection: the tile fills the lower-left corner of a physical render
        // window larger than it.
        Matrix fit{};
        const double sx = static_cast<double>(f.tile.width) / c.physical_width;
        const double sy = static_cast<double>(f.tile.height) / c.physical_height;
        fit[0] = sx;
        fit[5] = sy;
        fit[10] = 1;
        fit[12] = sx - 1;
        fit[13] = sy - 1;
        fit[15] = 1;
        const Matrix tile_projection = multiply(fit, c.projection);
        const IceTInt readback[4] = {static_cast<IceTInt>(region.x), static_cast<IceTInt>(region.y),
                                     static_cast<IceTInt>(region.w),
                                     static_cast<IceTInt>(region.h)};
        const auto tr = Clock::now();
        c.draw_callback(tile_projection.data(), c.modelview.data(), c.background.data(), readback,
                        make_image(&c.render));
        c.timing.render = seconds_since(tr);
      }
      src = {c.render_color.data(), c.render_depth.empty() ? nullptr : c.render_depth.data(),
             c.physical_width};
    }
    const auto ts = Clock::now();
    staged = stage_input(c, f, src, region);
    c.timing.buffer_read = seconds_since(ts);
  } catch (const std::exception& e) {
    code = code_of(e);
    message = e.what();
  }

  // 2. Agree on errors and on rebuilding the Compositor.
  const bool local_stale = code == ICET_NO_ERROR && !compositor_matches(c, f);
  if (agree_frame(c, code, message, local_stale)) {
    c.compositor.reset();
    std::string err;
    IceTEnum err_code = ICET_NO_ERROR;
    try {
      c.compositor = std::make_unique<Compositor>(c.mpi, f.tile.width, f.tile.height, f.opts);
      debug("numacomp schedule " + f.opts.strategy.to_string() + " for " + std::to_string(c.size) +
            " processes");
    } catch (const std::exception& e) {
      err = e.what();
      err_code = code_of(e);
    }
    agree_frame(c, err_code, err, false);  // the constructor agrees on bad options itself;
                                           // this catches failures after its agreement
  }

  // 3. Composite. The result holder asks for depth when IceT returns it or when empty pixels
  // need the background colour (numacomp gives them colour 0).
  const bool holds_result = !f.collect || c.rank == f.tile.display_rank;
  ImageView out;
  if (holds_result) {
    const bool want_depth = f.opts.mode != Mode::over && (f.result_depth || f.fill_background);
    std::byte* colour = c.color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? c.out_rgba.data()
                        : c.color_format == ICET_IMAGE_COLOR_NONE    ? nullptr
                                                                     : c.result_color.data();
    out = ImageView(ImageDesc{f.tile.width, f.tile.height, f.opts.precision, want_depth}, colour,
                    want_depth ? c.result_depth.data() : nullptr);
  }
  const FrameStats st = c.compositor->composite(staged.input, out, staged.valid);

  // 4. IceT's result.
  IceTImage image = icetImageNull();
  if (holds_result) {
    const Range range = f.collect ? Range{0, f.pixels} : c.compositor->owned();
    finish_result(c, f, range);
    c.valid_tile = range.empty() ? -1 : 0;
    c.valid_offset = static_cast<IceTInt>(range.begin);
    c.valid_num = static_cast<IceTInt>(range.size());
    image = make_image(&c.result);
  }
  c.timing.blend = st.composite_ms / 1000;
  c.timing.collect = st.gather_ms / 1000;
  c.timing.bytes_sent = st.bytes_sent;
  c.timing.total_draw = seconds_since(t0);
  c.timing.composite = c.timing.total_draw - c.timing.render - c.timing.buffer_read;
  return image;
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
