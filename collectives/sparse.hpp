// What travels between ranks: the wire format of a pixel (channels and precision), the active-pixel
// encoding of a piece, and the kernels that produce it from a working image and blend it into one
// without decoding to dense. The design and the measurements behind it are in docs/SPARSE.md.
//
// Encoding. A piece (a contiguous range of the working image) travels either dense (every pixel,
// in the wire format) or as run words plus its active pixels only:
//   runs:   RunWord{skip, count} words: skip inactive pixels, then `count` active ones (16 bits
//   each,
//           so a longer gap or run takes several words; trailing inactive pixels need no word);
//   colour: the active pixels' colour, packed, in the wire colour format;
//   depth:  the active pixels' depth, packed, in the wire depth format.
// The encoder counts both sizes and sends runs only when they are smaller with every run charged
// the work it costs downstream (sparse_pays), so an encoded piece of n pixels with a active pixels
// in R run words costs 4 R + a P or n P bytes (P: wire bytes per pixel) plus a 32-byte header:
// never more than dense plus the header, which is the bound the tests check.
// At 100% active a piece is one run (per 65535 pixels), so it goes dense and costs the header only.
//
// Active pixels: in z and depth mode those with depth < +infinity; in over mode those with any
// colour channel non-zero. Skipping the others is exact because the engine canonicalises them
// on input (z mode: a fragment at +infinity has colour 0; over mode: -0 becomes +0), so that for
// every x: x over empty == empty over x == x bit for bit, and the depth test between x and an
// empty pixel returns x.
//
// In place. A piece has a fixed home whose size is its dense size, which is what lets
// shared-memory peers read encoded pieces straight out of the sender's exposed memory, and keeps
// the pieces of one round, which are disjoint, from overlapping. In the working format
// (identity()) that home is the piece's own range of the working planes: a piece a rank sends is
// never read again by that rank in the same frame, so its active pixels are compacted to the
// start of the range; a piece read in place is not compacted at all: only its run words are
// written, and the reader finds each run's pixels at their own positions (PieceView::in_place).
// A narrower wire format has planes of its own (Planes::wire_color, wire_depth), pixel i at slot
// i, and a piece's home is its range's slots there. A pixel that a rank is only going to send
// can then be written there in the wire format when it is produced (loaded, or blended in the
// round before), never as a working pixel first: such a piece is "packed", and encoding it
// writes only what is stale (and compacts it when sparse). The run words go to a runs plane at
// the piece's offset in both cases.
#pragma once

#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/image.hpp"
#include "runtime/kernels.hpp"
#include "runtime/operators.hpp"
#include "runtime/region.hpp"

namespace numacomp {

// How pieces travel: dense (every pixel, sizes known in advance, no header) or sparse (a header,
// then runs and active pixels, or dense when that is smaller).
enum class Encoding : std::uint8_t { dense, sparse };
std::string_view to_string(Encoding e);
Encoding parse_encoding(std::string_view s);  // "dense" | "sparse"

// Depth on the wire. u16 and u24 quantise [near, far] (docs/SPARSE.md, "Depth on the wire").
enum class DepthWire : std::uint8_t { f32, u16, u24 };
std::string_view to_string(DepthWire d);
DepthWire parse_depth_wire(std::string_view s);  // "f32" | "u16" | "u24"

// Depth quantisation. Code c in [0, 2^bits - 2] stands for near + c (far - near) / (2^bits - 2);
// the top code is +infinity (empty). The working image of a quantising compositor holds codes (as
// floats, exact: every code is below 2^24), so the depth test compares codes.
// The rule that keeps the winner: quantising is monotonic (z1 <= z2 gives c1 <= c2), so it can
// only change a winner by making two different depths equal, after which the tie goes to the
// front fragment. Depths at least one step (far - near) / (2^bits - 2) apart never share a code,
// so a scene whose fragments at one pixel are equal or at least a step apart composites to the
// same winners as with float depth.
struct DepthCodec {
  DepthWire wire = DepthWire::f32;
  double near = 0, far = 0;

  bool quantised() const { return wire != DepthWire::f32; }
  int bits() const { return wire == DepthWire::u16 ? 16 : 24; }
  std::uint32_t empty_code() const { return (std::uint32_t{1} << bits()) - 1; }
  double steps() const { return static_cast<double>(empty_code() - 1); }
  double step() const { return (far - near) / steps(); }
  // z in [near, far] or +infinity (the caller checks); returns the code as a float:
  // floor((z - near) * (steps / (far - near)) + 1/2) in double. Every operation is monotonic
  // (correctly rounded, positive factor), so the code is monotonic in z; the relative error of the
  // double arithmetic (a few 2^-53) is the 1e-8-of-a-step margin of the rule above.
  float encode(float z) const {
    if (!quantised() || z == kEmptyDepth) return z;
    // u + 1/2 >= 0 for z >= near, where truncation is floor (and needs no libm call).
    const double u = (static_cast<double>(z) - near) * (steps() / (far - near));
    return static_cast<float>(static_cast<std::int64_t>(u + 0.5));
  }
  // encode() of n depths or +infinity in place (the caller checked the range; a code is then
  // below 2^24, and an int32 holds it as the int64 above does), vectorised.
  void encode(float* z, std::int64_t n) const {
    if (quantised()) quantise_depths(z, n, near, steps() / (far - near));
  }
  // The first of n depths or +infinity that is neither +infinity nor in [near, far] (n if none).
  std::int64_t first_outside(const float* z, std::int64_t n) const {
    // Whether there is one, in a loop of bitwise operations on the comparisons (it vectorises).
    unsigned any = 0;
    for (std::int64_t i = 0; i < n; ++i) {
      const double v = z[i];
      const unsigned inside = static_cast<unsigned>(v >= near) & static_cast<unsigned>(v <= far);
      const unsigned empty =
          std::bit_cast<std::uint32_t>(z[i]) == std::bit_cast<std::uint32_t>(kEmptyDepth);
      any |= ~(inside | empty) & 1u;
    }
    if (any == 0) return n;
    for (std::int64_t i = 0; i < n; ++i)
      if (z[i] != kEmptyDepth && !(z[i] >= near && z[i] <= far)) return i;
    return n;
  }
  // A code (or +infinity) back to a depth: near + code * (far - near) / steps, rounded once.
  float decode(float code) const {
    if (!quantised() || code == kEmptyDepth) return code;
    return static_cast<float>(near + static_cast<double>(code) * ((far - near) / steps()));
  }
  // decode() of n codes in place, vectorised.
  void decode(float* code, std::int64_t n) const {
    if (quantised()) dequantise_depths(code, n, near, (far - near) / steps());
  }
};

// What one pixel looks like on the wire.
struct WireFormat {
  Mode mode = Mode::z;                       // which pixels are active and how they blend
  ColorFormat work = ColorFormat::rgba32f;   // working precision (what blends)
  ColorFormat color = ColorFormat::rgba32f;  // colour precision on the wire (<= work)
  bool has_color = true;                     // false in depth mode
  bool alpha = true;                         // false: opaque, RGB travel and alpha is 1
  bool has_depth = true;                     // false in over mode and for gathers without depth
  DepthWire depth = DepthWire::f32;

  // The wire format of a mode: colour unless depth mode, depth unless over mode.
  static WireFormat of(Mode mode, ColorFormat work, ColorFormat color, bool alpha,
                       DepthWire depth) {
    return WireFormat{mode, work, color, mode != Mode::depth, alpha, mode != Mode::over, depth};
  }

  std::size_t color_bytes() const;  // per pixel
  std::size_t depth_bytes() const;  // per pixel
  std::size_t pixel_bytes() const { return color_bytes() + depth_bytes(); }
  bool operator==(const WireFormat&) const = default;
  // Pixels travel exactly as they are stored in the working planes (no conversion).
  bool identity() const {
    return (!has_color || (color == work && alpha)) && (!has_depth || depth == DepthWire::f32);
  }
};

struct RunWord {
  std::uint16_t skip, count;
};
inline constexpr std::int64_t kMaxRun = 65535;

// Describes one encoded piece; travels first in sparse mode (32 bytes).
struct PieceHeader {
  std::uint64_t pixels = 0;  // length of the piece
  std::uint64_t active = 0;  // pixels that travel (all of them when dense)
  std::uint64_t runs = 0;    // run words (0 when dense)
  std::uint64_t dense = 0;   // 1: every pixel travels, no run words

  std::uint64_t carried() const { return dense ? pixels : active; }
  std::size_t run_bytes() const { return static_cast<std::size_t>(runs) * sizeof(RunWord); }
  std::size_t color_bytes(const WireFormat& w) const {
    return static_cast<std::size_t>(carried()) * w.color_bytes();
  }
  std::size_t depth_bytes(const WireFormat& w) const {
    return static_cast<std::size_t>(carried()) * w.depth_bytes();
  }
  std::size_t payload_bytes(const WireFormat& w) const {
    return run_bytes() + color_bytes(w) + depth_bytes(w);
  }
  static PieceHeader dense_of(std::int64_t n) {
    return {static_cast<std::uint64_t>(n), static_cast<std::uint64_t>(n), 0, 1};
  }
};
static_assert(sizeof(PieceHeader) == 32);

// Whether a piece of `pixels` pixels with `active` active ones in `runs` run words travels sparse:
// when its run words and active pixels, with each run charged kRunCost pixels of work (the
// per-run cost of packing, blending and decoding a run, measured against dense pieces on noise),
// come to fewer bytes than the dense piece. Noise (runs of a few pixels) therefore goes dense,
// rendered objects (long runs) sparse.
inline constexpr std::uint64_t kRunCost = 64;
bool sparse_pays(std::uint64_t runs, std::uint64_t active, std::uint64_t pixels,
                 std::size_t pixel_bytes);

// Whether a header that came from a peer describes a piece of range x that a receive buffer of
// encoded_bound(w, x.size()) + 128 bytes holds: as many pixels as the range, active pixels and run
// words at most that many, dense 0 or 1, no run words when dense (the layout and the payload's
// size count them either way), and a sparse payload no larger than the dense one. A
// receiver checks this before it posts the payload's receive (a peer's header is untrusted).
bool valid_header(const PieceHeader& h, Range x, const WireFormat& w);
// Whether the run words of a sparse piece with a valid header stay inside range x and name
// exactly h.active pixels. The walk that blends and decodes a piece never leaves the range or the
// carried pixels whatever the words say (a piece whose words overrun is cut where they do), so
// this only tells a corrupt piece from a good one.
bool valid_runs(const PieceHeader& h, const RunWord* runs, Range x);

// The bound of the encoding, which every piece obeys: payload <= n P (dense) and the smaller of
// 4 R + a P and n P; with the header, at most n P + 32 bytes.
std::size_t encoded_bound(const WireFormat& w, std::int64_t pixels);

// Where an encoded piece lies (in a sender's working planes, or a receive buffer).
struct PieceView {
  PieceHeader h;
  const RunWord* runs = nullptr;
  const std::byte* color = nullptr;
  const std::byte* depth = nullptr;
  bool in_place = false;  // runs name pixels at their own positions in the piece (not compacted)
  // The TileMask flags of the image the piece lies in (Planes::tiles; null: none), indexed by
  // image pixel, not by the piece's.
  const std::uint8_t* tiles = nullptr;
};

// A receive buffer's layout for a piece: runs, colour and depth each on a 64-byte boundary.
// A buffer of encoded_bound(w, n) + 128 bytes holds any piece of up to n pixels.
struct BufferLayout {
  std::size_t runs = 0, color = 0, depth = 0, end = 0;
  static BufferLayout of(const PieceHeader& h, const WireFormat& w);
};

// Working planes: colour (working format, null in depth mode) and depth (null in over mode), and,
// for a wire format that is not the identity, the wire planes where pieces lie narrowed: the wire
// colour and depth of working pixel i at wire_color + i * color_bytes() and wire_depth + i *
// depth_bytes() (a piece of range r is compacted to start at r.begin's slots). On the GPU with the
// sparse encoding, `tiles` are the image's TileMask flags (runtime/image.hpp; null: none).
struct Planes {
  std::byte* color = nullptr;
  float* depth = nullptr;
  std::byte* wire_color = nullptr;
  std::byte* wire_depth = nullptr;
  std::uint8_t* tiles = nullptr;
};

// Where the pixels a working image borrows lie in the caller's input: working pixel d (row
// d / width, column d % width) is image pixel (rows[row] or row, column), which the input holds
// at (image row - y0) * stride + column - x0.
struct Lender {
  Planes planes;  // the input's, only read
  std::int64_t width = 0, stride = 0, x0 = 0, y0 = 0;
  const std::vector<std::int64_t>* rows = nullptr;  // working row -> image row; null or empty: same

  std::int64_t at(std::int64_t d) const {
    const std::int64_t row = d / width;
    const std::int64_t image_row =
        rows && !rows->empty() ? (*rows)[static_cast<std::size_t>(row)] : row;
    return (image_row - y0) * stride + (d - row * width) - x0;
  }
  // The end of working pixel d's row: a borrowed stretch is contiguous in the input up to there.
  std::int64_t row_end(std::int64_t d) const { return (d / width + 1) * width; }
};

// What the first blend finds in a rank's own pixels that its load left unread (over mode, rgba32f
// working and input colour, any wire colour format): the load marks them valid and borrowed without
// reading them, and the blend that reads them looks at them as it blends them (over_own_rgba32f;
// with a narrower wire, each chunk loaded into a buffer in cache first), so each is read from
// memory once. A -0 channel is handled where it is found (the stretch blended again from its
// canonical copy), so the bytes are loading's; non-finite colour fails the frame, which the caller
// learns from `failed` before any output is written.
struct OwnCheck {
  std::atomic<bool> failed{false};
  std::atomic<std::int64_t> active{0};  // active pixels among them
  void reset() {
    failed.store(false, std::memory_order_relaxed);
    active.store(0, std::memory_order_relaxed);
  }
};

// Which pixels of a working image hold data: one bit per pixel. Pixels whose bit is clear are
// empty by definition and their memory is stale, so an image with a small valid region is neither
// read nor cleared outside it. Operations touch only the range they are given: pieces that share
// a row are encoded and blended independently (a per-row interval could not say that).
//
// A mask that tracks activity (reset with track_active) also knows which valid pixels are active
// (a fragment in z and depth mode, any colour in over mode), exactly: the load marks them as it
// reads them and a blend marks what it writes, so the encoder finds the runs of a piece in these
// bits without reading its pixels. Valid pixels not marked active are empty. Without tracking the
// encoder reads the pixels.
//
// A valid pixel may also be borrowed: its data is still in the caller's input (where a Lender
// says), bit for bit what loading would have written (load_active with a lend range). A blend
// reads it from there (blend_piece with `from`), and settle() copies it where nothing blends onto
// it; no other operation may see a borrowed pixel.
class ValidMask {
 public:
  // Nothing valid, nothing active, nothing borrowed; `lending`: load_active may lend pixels.
  // `concurrent`: threads may mark disjoint ranges at once, so a word two ranges share is ORed
  // atomically (otherwise plainly: an atomic OR waits for every store before it, such as the
  // copy of the pixels it marks).
  void reset(std::int64_t pixels, bool track_active = false, bool lending = false,
             bool concurrent = false);
  void set(std::int64_t b, std::int64_t e);  // [b, e) now holds data
  // [b, e) holds active pixels (and is valid); with tracking only.
  void set_active(std::int64_t b, std::int64_t e);
  // Pixel at + i is active where bit i % 64 of bits[i / 64] is set (i < m); with tracking only,
  // the pixels made valid by set().
  void add_active(std::int64_t at, const std::uint64_t* bits, std::int64_t m);
  bool tracks_active() const { return track_; }
  // Calls f(b, e) for the maximal valid sub-ranges of r, in order.
  template <class F>
  void for_valid(Range r, F&& f) const {
    for_stretches(bits_, r, f);
  }
  // Calls f(b, e) for the maximal active sub-ranges of r, in order (with tracking); an f that
  // returns bool stops the walk by returning false.
  template <class F>
  void for_active(Range r, F&& f) const {
    for_stretches(active_, r, f);
  }
  // Calls f(b, e) for the maximal stale (not valid) sub-ranges of r, in order.
  template <class F>
  void for_stale(Range r, F&& f) const {
    for (std::int64_t i = r.begin; i < r.end;) {
      const std::int64_t b = find(i, r.end, false);
      if (b == r.end) return;
      const std::int64_t e = find(b, r.end, true);
      f(b, e);
      i = e;
    }
  }
  bool all_valid(Range r) const { return find(r.begin, r.end, false) == r.end; }
  // Makes every pixel of r valid, writing empty pixels into the part that was stale.
  void make_valid(const WireFormat& w, const Planes& p, Range r);
  // The first index in [i, end) whose bit equals `value` (true: valid), or end.
  std::int64_t find(std::int64_t i, std::int64_t end, bool value) const {
    return find_in(bits_, i, end, value);
  }

  // [b, e), valid already, is borrowed.
  void lend(std::int64_t b, std::int64_t e);
  bool lends() const { return lent_any_; }
  // The first index in [i, end) whose borrowed bit equals `value`, or end.
  std::int64_t find_borrowed(std::int64_t i, std::int64_t end, bool value) const {
    return lent_any_ ? find_in(lent_, i, end, value) : (value ? end : i);
  }
  // Copies the borrowed pixels of r from `from` into the working planes p; they stay marked.
  void settle(const WireFormat& w, const Lender& from, const Planes& p, Range r) const;
  // settle() for borrowed pixels the load left unchecked (OwnCheck): each copied, then looked at
  // and marked as loading would have (-0 stored as +0, active pixels marked and counted,
  // non-finite colour noted), and borrowed no longer. rgba32f over mode.
  void settle_checking(const WireFormat& w, const Lender& from, const Planes& p, Range r,
                       OwnCheck& check);
  // Nothing is borrowed any more (every borrowed pixel was blended or settled).
  void end_lending();

 private:
  static std::int64_t find_in(const std::vector<std::uint64_t>& bits, std::int64_t i,
                              std::int64_t end, bool value);
  template <class F>
  static void for_stretches(const std::vector<std::uint64_t>& bits, Range r, F&& f) {
    for (std::int64_t i = r.begin; i < r.end;) {
      const std::int64_t b = find_in(bits, i, r.end, true);
      if (b == r.end) return;
      const std::int64_t e = find_in(bits, b, r.end, false);
      if constexpr (std::is_same_v<decltype(f(b, e)), bool>) {
        if (!f(b, e)) return;  // f asked to stop
      } else {
        f(b, e);
      }
      i = e;
    }
  }
  std::vector<std::uint64_t> bits_, active_, lent_;
  bool track_ = false, lent_any_ = false, concurrent_ = false;
};

// Converts n colour pixels between formats with exactly the rules of convert() (runtime/image.hpp),
// but inline and typed. dst may overlap src if it does not start after it and is not wider.
void convert_colors(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n);

// Writes empty pixels (colour 0, depth +infinity) over [b, e) of the working planes.
void clear_pixels(const WireFormat& w, const Planes& p, std::int64_t b, std::int64_t e);

// Loads n input pixels (src index s..s+n) into the working planes (index d..d+n): colour rounded
// to the wire colour format and widened back to the working format (so every rank's own
// fragments carry the precision its received ones do), depth NaN to +infinity and quantised when
// the codec says so, inactive pixels canonicalised (see the top of this file). Returns the number
// of active pixels. Throws Error when `opaque` and an active pixel's alpha is not 1, or a depth
// lies outside the codec's range. The source may be the destination itself (a lent framebuffer):
// pixels already in the working format are then not copied.
std::int64_t load_pixels(const WireFormat& w, const DepthCodec& codec, bool opaque,
                         const ConstImageView& src, std::int64_t s, const Planes& p, std::int64_t d,
                         std::int64_t n);

// What load_active found.
struct LoadStats {
  std::int64_t active = 0;
  bool nonfinite = false;  // some colour read is NaN or infinite for w.color (sanitize.hpp)
};
// load_pixels for a compositor's frame: the same pixels, but background is recognised while it is
// read and left alone. In z and depth mode, stretches without a fragment are neither converted nor
// written (a chunk with many short stretches is loaded whole, as load_pixels does); only what was
// written is marked in `valid`, whose other bits must be clear. With `check_finite`, the colour of
// every pixel read is tested for non-finite values in the same pass (no error is thrown for them:
// the caller reports them with require_finite, which names the pixels). Input depths at or
// beyond `far` are background too, as NaN is (a renderer's cleared depth buffer: 1 in OpenGL).
//
// Chunks of working range `lend` whose loaded bytes would equal the input's (in z and depth mode
// every pixel a fragment, depth not quantised; in over mode every pixel active and canonical;
// colour in the working format that the wire does not narrow) are not copied but marked borrowed
// in `valid`: the caller's Lender must then map working pixel d + i to input pixel s + i.
//
// With `keep` (a wire format that is not the identity), the pixels outside working range *keep
// are packed: written into the wire planes in the wire format (the bytes encode_piece would write
// there), not into the working planes. Stale pixels stay stale in both.
//
// `ahead`: the input pixels are asked for kLoadAhead pixels before they are read (for rows read at
// a pitch, which the hardware prefetcher does not stream; contiguous rows it does, better alone).
LoadStats load_active(const WireFormat& w, const DepthCodec& codec, bool opaque,
                      const ConstImageView& src, std::int64_t s, const Planes& p, std::int64_t d,
                      std::int64_t n, ValidMask& valid, bool check_finite, float far = kEmptyDepth,
                      Range lend = {}, std::optional<Range> keep = std::nullopt,
                      bool ahead = false);

// Asks for input pixels [at, at + n) of `src` (colour and depth) to be brought into the cache.
void prefetch_pixels(const ConstImageView& src, std::int64_t at, std::int64_t n);
// How far ahead load_active asks (two of its chunks: the distance that measured best for rows at
// a pitch), and how much of the next such row a caller should ask for before loading a row.
inline constexpr std::int64_t kLoadAhead = 512;

// Encodes piece r of the working planes in place (see the top of this file): with
// Encoding::sparse the smaller of runs and dense, with Encoding::dense always dense. `runs` is the
// runs plane at r.begin (room for r.size() words). Dense pieces are made valid first, so stale
// memory never travels. With `in_place` (the reader maps these planes) and an identity wire
// format, sparse pieces write the run words only and leave every pixel where it is. Returns the
// header; the piece then lies at piece_at(..., in_place) with the same `in_place`.
// `packed`: every valid pixel of r is in the wire planes already (load_active or blend_piece
// with a `keep` that r lies outside), and only stale pixels are written (and a sparse piece
// compacted, from the mask's activity, which must be tracked).
PieceHeader encode_piece(const WireFormat& w, const Planes& p, ValidMask& valid, Range r,
                         RunWord* runs, Encoding e, bool in_place = false, bool packed = false);
// The encoded piece r of planes `p` (whose runs plane at r.begin is `runs`).
PieceView piece_at(const WireFormat& w, const PieceHeader& h, const Planes& p, Range r,
                   const RunWord* runs, bool in_place = false);

// Blends an encoded piece into the working planes' range r (the accumulator), as the front
// operand when `incoming_front`, else as the back one. Only active pixels are touched; stale parts
// of the accumulator they land on are made valid first. Returns the pixels blended.
// With `from` (where the input holds the borrowed pixels), the accumulator's borrowed pixels are
// read from there, and those the piece does not reach are settled: afterwards range r holds no
// pixel that needs `from`.
// With `keep` (a wire format that is not the identity; the last piece blended into r this
// round), the valid pixels of r outside *keep are packed as load_active packs them: blended ones
// written straight into the wire planes, the others narrowed there from the accumulator.
// `check`: the borrowed pixels are unchecked ones (OwnCheck), looked at as they are blended or
// settled.
std::int64_t blend_piece(const WireFormat& w, const PieceView& in, const Planes& acc,
                         ValidMask& valid, Range r, bool incoming_front,
                         const Lender* from = nullptr, std::optional<Range> keep = std::nullopt,
                         OwnCheck* check = nullptr);

// The last blend of range r written into `out` instead of the accumulator (identity wire format
// only): working pixel i at out pixel i, or where `rows` maps its row (as decode_piece maps rows;
// `width` pixels a row). Every pixel of r is written, as blend_piece followed by decode_own would
// write it: incoming pixels blended onto this rank's (read from the accumulator, or from `from`
// where borrowed) or placed where it has none, this rank's pixels that no incoming pixel reaches
// carried over, and pixels empty on both sides written empty. Neither the accumulator nor the mask
// changes. Returns the pixels blended and those that carry data.
struct BlendOut {
  std::int64_t blended = 0, carried = 0;
};
BlendOut blend_piece_out(const WireFormat& w, const PieceView& in, const Planes& acc,
                         const ValidMask& valid, Range r, bool incoming_front, const Lender* from,
                         const Planes& out, std::int64_t width,
                         const std::vector<std::int64_t>& rows);

// Writes an encoded piece that covers working range r into `out` (full image, any colour format):
// active pixels converted from the wire format, inactive ones empty. `rows` maps working rows to
// image rows (empty: identity). In z and depth mode with `with_depth` the depth plane gets the
// depth (dequantised by `codec`); otherwise an output depth plane gets +infinity. Depth mode
// writes colour 0.
void decode_piece(const WireFormat& w, const DepthCodec& codec, const PieceView& in, Range r,
                  const ImageView& out, const std::vector<std::int64_t>& rows, bool with_depth);

// Writes working range r of planes p into `out` as encode_piece followed by decode_piece would (the
// same bytes), without moving the pixels first: each valid stretch goes through the wire format
// in blocks on the stack (when the wire is not the identity), every stale pixel is written empty.
// Returns the valid pixels of r. Rules for `rows`, `with_depth` and depth mode as decode_piece.
std::int64_t decode_own(const WireFormat& w, const DepthCodec& codec, const Planes& p,
                        const ValidMask& valid, Range r, const ImageView& out,
                        const std::vector<std::int64_t>& rows, bool with_depth);

// Row interleaving for load balance: working row v holds image row rows[v]. Blocks of `block`
// rows are dealt round-robin to `parts` classes (row y to class (y / block) mod parts) and the
// classes laid out one after another, so every contiguous part of the working image, and so every
// radix-k piece, samples the whole image. Returns the identity when parts <= 1.
std::vector<std::int64_t> interleaved_rows(std::int64_t height, int parts, std::int64_t block = 1);
// The rows of a block when a width x height image is interleaved over `parts` classes: enough for
// kInterleaveBlockPixels pixels, so that a rank reads and writes its rows in long stretches (each
// jump between stretches costs the hardware prefetcher a new stream), but no more than leaves
// every class kInterleaveBlocks blocks, so that the classes still sample the whole image; 1 row
// for small images.
inline constexpr std::int64_t kInterleaveBlockPixels = std::int64_t{1} << 15;
inline constexpr std::int64_t kInterleaveBlocks = 8;
std::int64_t interleave_block(std::int64_t width, std::int64_t height, int parts);

}  // namespace numacomp
