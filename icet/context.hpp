// Internals of numacomp's IceT 2.x layer: the context (IceT's state, kept as typed fields rather
// than IceT's table of untyped entries), the error model at the C boundary, and the mapping from
// IceT strategies to numacomp schedules. The layer is thin: every tile of a frame is composited
// by a numacomp::Compositor, built once per (communicator, tile size, display rank, options) and
// reused.
#pragma once

#include <IceT.h>
#include <mpi.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "transport/progress.hpp"

namespace numacomp::icet {

// --- errors
// --------------------------------------------------------------------------------------- Inside
// the layer errors are exceptions (runtime/error.hpp); guarded() at every C entry point turns them
// into IceT's error code and a diagnostic, so no exception crosses the C boundary.
class IcetError : public std::runtime_error {
 public:
  IcetError(IceTEnum code, const std::string& what) : std::runtime_error(what), code_(code) {}
  IceTEnum code() const { return code_; }

 private:
  IceTEnum code_;
};

[[noreturn]] void fail(IceTEnum code, const std::string& message);

// Records a diagnostic the way IceT does (icetGetError reports the first error, or a later one
// of a more severe level) and prints it when the diagnostic level asks for it. Never throws.
void raise(IceTEnum code, IceTBitField level, const std::string& message) noexcept;
inline void raise_error(IceTEnum code, const std::string& m) noexcept {
  raise(code, ICET_DIAG_ERRORS, m);
}
inline void raise_warning(IceTEnum code, const std::string& m) noexcept {
  raise(code, ICET_DIAG_WARNINGS, m);
}
void debug(const std::string& message) noexcept;

// The error an exception stands for: IcetError its code, std::bad_alloc ICET_OUT_OF_MEMORY,
// numacomp::Error (bad options, ranks that disagree) ICET_INVALID_VALUE, anything else
// ICET_SANITY_CHECK_FAIL.
IceTEnum code_of(const std::exception& e) noexcept;
void raise_current_exception() noexcept;  // call inside a catch block

template <class R, class F>
R guarded(R fallback, F&& f) noexcept {
  try {
    return f();
  } catch (...) {
    raise_current_exception();
  }
  return fallback;
}
template <class F>
void guarded_void(F&& f) noexcept {
  try {
    f();
  } catch (...) {
    raise_current_exception();
  }
}

// --- communicators
// ---------------------------------------------------------------------------------- The MPI
// communicator of an IceTCommunicator made by icetCreateMPICommunicator, or MPI_COMM_NULL.
MPI_Comm mpi_comm_of(IceTCommunicator comm);

// --- images
// ----------------------------------------------------------------------------------------- What an
// IceTImage's opaque_internals points to. Buffers belong to the context.
struct ImageRecord {
  static constexpr std::uint32_t kMagic = 0x4E434954;  // "NCIT"
  std::uint32_t magic = kMagic;
  IceTEnum color_format = ICET_IMAGE_COLOR_NONE;
  IceTEnum depth_format = ICET_IMAGE_DEPTH_NONE;
  IceTSizeType width = 0, height = 0;
  std::byte* color = nullptr;
  float* depth = nullptr;
};

std::size_t color_pixel_bytes(IceTEnum color_format);  // 16, 4, 12 or 0
IceTImage make_image(ImageRecord* record);

// --- the context
// ------------------------------------------------------------------------------------
struct Tile {
  IceTInt x = 0, y = 0, width = 0, height = 0;
  int display_rank = 0;
};

// The tiled display an icetAddTile sequence defines, as IceT derives it: the global viewport
// (the bounding box of the tiles; all zero without tiles), the largest tile width and height, and
// the tile this rank displays (-1 for none).
struct Display {
  IceTInt x = 0, y = 0, width = 0, height = 0;
  IceTInt max_width = 0, max_height = 0;
  IceTInt displayed = -1;
};
Display display_of(const std::vector<Tile>& tiles, int rank);
// IceT's icetGetViewportProject: the projection (column-major) that maps the region x, y, width,
// height of the global viewport onto normalised device coordinates [-1, 1]^2, to be multiplied
// in front of the application's projection. tile_projection is that of a tile's region.
std::array<double, 16> viewport_projection(const Display& d, std::int64_t x, std::int64_t y,
                                           std::int64_t width, std::int64_t height);
std::array<double, 16> tile_projection(const Display& d, const Tile& t);

// Per-frame times in seconds and bytes, this rank, as IceT reports them after a frame.
struct Timing {
  double render = 0, buffer_read = 0, blend = 0, composite = 0, collect = 0, total_draw = 0;
  std::uint64_t bytes_sent = 0;
};

inline constexpr IceTEnum kStrategyUndefined = static_cast<IceTEnum>(-1);
inline constexpr std::size_t kNumEnables = ICET_STATE_ENABLE_END - ICET_STATE_ENABLE_START;

struct Context {
  static constexpr std::uint32_t kMagic = 0x4E43434F;  // "NCCO"
  std::uint32_t magic = kMagic;

  IceTCommunicator comm = ICET_COMM_NULL;  // the context's own duplicate
  MPI_Comm mpi = MPI_COMM_NULL;            // its MPI communicator (owned by comm)
  int rank = 0, size = 1;

  // State set by the IceT calls.
  IceTBitField diag_level = ICET_DIAG_ALL_NODES | ICET_DIAG_WARNINGS;
  IceTEnum color_format = ICET_IMAGE_COLOR_RGBA_UBYTE;
  IceTEnum depth_format = ICET_IMAGE_DEPTH_FLOAT;
  IceTEnum composite_mode = ICET_COMPOSITE_MODE_Z_BUFFER;
  IceTEnum strategy = kStrategyUndefined;
  IceTEnum si_strategy = ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC;
  // Both hold whatever icetStateSetInteger stored, as in IceT; they are interpreted when a frame
  // is composited: magic_k by radixk_factors, max_image_split not at all, since numacomp always
  // splits the image among all of a round's partners (IceT's "no limit", a value below 1).
  IceTInt magic_k = ICET_MAGIC_K_DEFAULT;
  IceTInt max_image_split = ICET_MAX_IMAGE_SPLIT_DEFAULT;
  std::vector<Tile> tiles;  // in icetAddTile order; a tile's index is its IceT tile number
  IceTInt physical_width = 0, physical_height = 0;
  std::vector<IceTInt> composite_order;  // rank at each position, front first
  std::array<bool, kNumEnables> enabled{};
  std::vector<double> bounds;  // x, y, z of each bounding vertex
  IceTDrawCallbackType draw_callback = nullptr;

  // State of the last frame, reported by icetGet*.
  IceTInt frame_count = 0;
  std::array<float, 4> background{}, true_background{};
  IceTInt background_word = 0, true_background_word = 0;
  bool need_background_correction = false;
  std::array<double, 16> projection{}, modelview{};
  std::array<IceTInt, 4> contained_viewport{};
  double near_depth = -1, far_depth = 1;
  std::vector<char> contained_tiles;       // per tile: this rank's geometry projects into it
  std::vector<IceTInt> rendered_viewport;  // empty or x, y, width, height
  bool pre_rendered = false;
  bool is_drawing = false;
  IceTInt valid_tile = -1, valid_offset = 0, valid_num = 0;
  Timing timing;

  // Compositing resources, allocated once and reused while the sizes stay the same. One
  // Compositor per distinct (tile size, display rank) of the display: the display rank is the
  // root of the Compositor's gather, fixed when it is built. tile_compositor gives each tile's.
  std::vector<std::unique_ptr<Compositor>> compositors;
  std::vector<std::size_t> tile_compositor;
  // A display composited in one collective (draw.cpp), each tile a result part on its display
  // rank: tiles that form a grid of equal-width columns, one Compositor over the global
  // viewport's buffers read as rows of one tile's width (display_kind 1), or tiles of one size
  // drawn one after another into one Compositor's framebuffer (display_kind 2). Built for the
  // tile layout of digest display_digest, with the frame's options.
  std::unique_ptr<Compositor> display_compositor;
  std::uint32_t display_digest = 0;
  int display_kind = 0;
  std::vector<std::byte> in_color;  // staged input colour in the working format
  std::vector<float> in_depth;      // windowed input depth (a buffer wider than the tile)
  std::vector<std::byte> out_rgba;  // result in RGBA32F before packing to RGB_FLOAT
  std::vector<std::byte> dummy;     // colour stand-in for ICET_IMAGE_COLOR_NONE (always zero)
  ImageRecord result;
  std::vector<std::byte> result_color;
  std::vector<float> result_depth;
  ImageRecord render;  // the image a draw callback renders into (the physical render size)
  std::vector<std::byte> render_color;
  std::vector<float> render_depth;
  std::string schedule_name;
  // The frame's agreement through shared memory when every rank shares one host (made in the
  // first frame, which every rank runs; null: MPI_Allreduce).
  std::unique_ptr<HostMax> host_max;
  bool host_max_made = false;
  // This rank's part of a frame's agreement besides its error (draw.cpp): its tiles' digest, the
  // display kind it can composite, whether it lacks a tile Compositor, whether its display
  // Compositor is current.
  struct FramePart {
    std::uint32_t digest = 0;
    int kind = 0;
    bool stale = false;
    bool display_current = false;
    bool operator==(const FramePart&) const = default;
  };
  // The last frame's agreement while it stands (draw.cpp, "frames on a standing agreement"): the
  // first Compositor that frame called (null: none stands, the same on every rank); this rank's
  // part as the next frame would bring it if nothing changed; the agreed display kind; dirty while
  // this rank has not finished a frame since.
  struct Agreed {
    Compositor* first = nullptr;
    FramePart part;
    int kind = 0;
    bool dirty = false;
  } agreed;

  bool is_enabled(IceTEnum pname) const { return enabled[pname - ICET_STATE_ENABLE_START]; }
};

Context* current() noexcept;
Context& require_current();  // throws ICET_INVALID_OPERATION when no context is current

// --- strategies
// --------------------------------------------------------------------------------------- The
// numacomp schedule an IceT (strategy, single-image strategy, ICET_MAGIC_K) state maps to at
// `ranks` ranks; docs/ICET.md explains each mapping. Throws for an undefined strategy.
struct Schedule {
  Strategy strategy;
  std::vector<int> k;  // resolved k-vector
  int folded = 0;      // ranks folded away before the rounds
};
Schedule resolve_schedule(const Context& c);

// Factors n into radix-k rounds of at most magic_k each (the largest such factor first); a prime
// factor larger than magic_k becomes a round of its own, as in IceT's radix-k. magic_k below 2
// (icetStateSetInteger stores any value, as IceT does) means ICET_MAGIC_K_DEFAULT.
std::vector<int> radixk_factors(int n, int magic_k);

}  // namespace numacomp::icet
