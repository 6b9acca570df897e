// The two parameters of the plan executor (collectives/compositor.cpp): where a rank's working
// image lives and what is done to its pixels (the pixel backend, one for host memory and one for
// device memory), and how the exposed memory every mapped peer reads is laid out. The executor
// walks the plan (fold, rounds, gather) once for both; a backend never decides which peer is
// reached how (the transport does, per peer) nor in which order pieces blend (the plan does).
//
// Internal to the library: applications use Compositor.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "collectives/sparse.hpp"
#include "runtime/image.hpp"
#include "runtime/region.hpp"

namespace numacomp {

struct CompositeOptions;
struct PlanProgram;
struct RowMaps;

// The exposed memory of every rank, one layout for all of them: colour plane, depth plane, wire
// planes (a wire format that is not the identity: collectives/sparse.hpp), runs plane (sparse
// encoding), tile flags (the GPU's sparse encoding: `tile_flags` bytes, a TileMask) and
// piece-header slots, each starting on `align` bytes. A mapped peer's
// memory is read through the same layout at the peer's base address. The root of a lent result
// (CompositeOptions::lend_result) exposes `with_result` bytes: after them, the result's colour at
// `result_color` and its depth (z and depth mode) at `result_depth`, in the working format.
struct ExposedLayout {
  std::size_t color = 0, depth = 0, wire_color = 0, wire_depth = 0, runs = 0, tiles = 0,
              headers = 0, bytes = 0;
  std::size_t result_color = 0, result_depth = 0, with_result = 0;
  bool has_color = false, has_depth = false, has_wire_color = false, has_wire_depth = false,
       has_tiles = false;

  static ExposedLayout of(const ImageDesc& work, const WireFormat& wire, bool sparse,
                          std::size_t header_slots, std::size_t align, std::size_t tile_flags = 0);
  Planes planes(std::byte* base) const {
    return Planes{has_color ? base + color : nullptr,
                  has_depth ? reinterpret_cast<float*>(base + depth) : nullptr,
                  has_wire_color ? base + wire_color : nullptr,
                  has_wire_depth ? base + wire_depth : nullptr,
                  has_tiles ? reinterpret_cast<std::uint8_t*>(base + tiles) : nullptr};
  }
  // A peer's memory is only read through these; Planes is shared with the writing kernels.
  Planes planes(const std::byte* base) const { return planes(const_cast<std::byte*>(base)); }
  RunWord* runs_of(std::byte* base) const { return reinterpret_cast<RunWord*>(base + runs); }
  const RunWord* runs_of(const std::byte* base) const {
    return reinterpret_cast<const RunWord*>(base + runs);
  }
  PieceHeader* headers_of(std::byte* base) const {
    return reinterpret_cast<PieceHeader*>(base + headers);
  }
  const PieceHeader* headers_of(const std::byte* base) const {
    return reinterpret_cast<const PieceHeader*>(base + headers);
  }
};

// What one frame's pixels go through. Pieces are described by PieceView (collectives/sparse.hpp);
// their bytes lie in this rank's working memory, in a mapped peer's, or in a host buffer that a
// message was received into. Every call may be asynchronous on a device; flush() waits for all of
// them, and the executor calls it before it publishes a stage or posts a send of staged bytes.
class PixelBackend {
 public:
  virtual ~PixelBackend() = default;

  // Called once, after the transport exposed this rank's memory laid out as `layout`.
  virtual void attach(std::byte* exposed, const ExposedLayout& layout) = 0;
  // Sizes the staging of message pieces once: `slots` buffers of `bytes` each (room for any
  // encoding of the largest piece received), and whether whole-image staging in host memory is
  // needed (device: sends to and results from message peers). Host: plain memory.
  virtual void reserve(std::size_t slots, std::size_t bytes, bool whole_image) = 0;
  // Receive buffer `slot` (host memory, `bytes` as reserved).
  virtual std::byte* slot(std::size_t i) = 0;

  // Checks of a frame's buffers that depend on where they live (throws Error).
  virtual void check_frame(const ConstImageView& input, const ImageView& output,
                           bool wants_output) const = 0;
  // Loads this rank's input (pixels outside `valid` empty) into the working planes: checks its
  // data (finite colour, the promises of opaque and quantised depth), converts and canonicalises.
  // Returns the active pixels loaded. `first_blend` is the working range of this rank's first
  // blend: the frame reads its pixels there only through that blend, so a backend may leave them
  // in the input (which stays alive and unchanged until the frame ends) and read them from there.
  // `keep` (given with a wire format that is not the identity, when the stage after the load
  // encodes every loaded pixel outside working range *keep in that format): those pixels may be
  // written packed (collectives/sparse.hpp), and encode() then finds them so.
  // `defer` (host only; rgba32f over mode, an rgba32f input that is not the working image): the
  // load leaves the blocks of `first_blend` that look dense unread, and the first blend looks at
  // them as it blends them (OwnCheck, collectives/sparse.hpp), so each is read from memory once;
  // afterwards deferred_failed() says whether any of them is not finite and
  // deferred_active() counts the active ones. An error in the rest of the input is the one
  // loading every pixel gives (the first in the input's order).
  virtual std::int64_t load(const ConstImageView& input, const Rect& valid, Range first_blend,
                            std::optional<Range> keep, bool defer) = 0;
  virtual bool deferred_failed() const { return false; }
  virtual std::int64_t deferred_active() const { return 0; }
  // Encodes range x of the working planes in place for one reader (encode_piece); returns the
  // header. The piece then lies at piece_at(w, h, planes, x, runs + x.begin, in_place).
  virtual PieceHeader encode(const WireFormat& w, Range x, Encoding e, bool in_place) = 0;
  // The bytes of encoded piece x of the working planes, in host memory for a message (the device
  // copies them out; they are complete after flush()).
  virtual PieceView outgoing(const WireFormat& w, const PieceHeader& h, Range x) = 0;
  // Where the root receives a message peer's result x in host memory (the device stages it; the
  // host receives into the working planes at x).
  virtual PieceView landing(const WireFormat& w, const PieceHeader& h, Range x) = 0;
  // A piece received into host memory (into slot `slot`, or at landing() when slot < 0) made
  // readable by blend_add and decode (the device copies it into device memory).
  virtual PieceView received(const WireFormat& w, const PieceView& v, Range x, int slot) = 0;

  // One round's blending into the working planes' range `mine`, sources in the plan's order:
  // each front source goes in front of the accumulator, each back source behind it. A backend may
  // blend each source as it is added or all of them in one pass at blend_end; the result is the
  // same bit for bit. Returns the pixels blended. `sources`: how many blend_add calls follow;
  // `keep` as load's, for the stage after this blend.
  virtual void blend_begin(Range mine, int sources, std::optional<Range> keep) = 0;
  virtual void blend_add(const WireFormat& w, const PieceView& v, bool front) = 0;
  virtual std::int64_t blend_end() = 0;
  // Called after blend_begin of a blend with one source, before it is added: asks that the blend
  // write every pixel of `mine` into the output `out` (where decode_own would write it, the same
  // bytes) and leave the working planes without them. False where the backend cannot (then the
  // blend is an ordinary one).
  virtual bool blend_into(const ImageView& out) {
    (void)out;
    return false;
  }
  // After a blend_into blend: the pixels of `mine` that carry data (as decode_own counts them).
  virtual std::int64_t carried_into() const { return 0; }

  // Writes encoded piece v, covering working range x, into the output (any colour format; host
  // or, for the device, device memory); `with_depth` as decode_piece.
  virtual void decode(const WireFormat& w, const PieceView& v, Range x, const ImageView& out,
                      bool with_depth) = 0;
  // Writes this rank's own range x of the working planes into the output through wire format w,
  // the bytes that encoding it and decoding the piece would write, without moving it first.
  // Returns the pixels that carry data (the others are written empty).
  virtual std::int64_t decode_own(const WireFormat& w, Range x, const ImageView& out,
                                  bool with_depth) = 0;
  // --- One pass (CompositeOptions::one_pass): ranks that share one device take turns on it, so
  // instead of the rounds the root runs the whole plan in one pass over every rank's pixels.
  // The most ranks such a pass takes (0: the backend has none).
  virtual int one_pass_ranks() const { return 0; }
  // This rank's part of such a frame, instead of load(): checks the input's data as load() does
  // and returns the planes the root's pass reads (colour in the working format). They are the
  // input's own when it is the working image, or when `in_place` (the root reads its own input in
  // its process) and its colour is in the working format; otherwise the input is copied into the
  // working planes (colour converted) as it is, since the pass canonicalises what it reads.
  virtual Planes stage_for_pass(const ConstImageView& input, bool in_place);
  // On the root: the plan's result from every rank's planes (indexed by rank; the peers' in their
  // mapped memory) into `out` (this backend's memory, the working format), every plane it has:
  // in over mode its depth, if any, +infinity; in depth mode its colour, if any, empty.
  virtual void run_pass(const PlanProgram& program, const std::vector<Planes>& sources,
                        const ImageView& out);

  // Writes empty depth (+infinity) over the whole output depth plane.
  virtual void clear_depth(const ImageView& out) = 0;
  // Waits until the work issued so far is complete.
  virtual void flush() {}
  // The same after a failed frame, ignoring errors: work still queued (a copy out of a mapped
  // peer's memory) must not outlive the frame whose peers and buffers it reads.
  virtual void drain() noexcept {}
};

// The host backend: working image in the transport's host memory, SIMD kernels, `threads` threads
// per large loop (collectives/host_backend.cpp); `maps` (collectives/compositor.hpp) outlives it.
std::unique_ptr<PixelBackend> make_host_backend(const CompositeOptions& o, const WireFormat& wire,
                                                const DepthCodec& codec, std::int64_t width,
                                                std::int64_t height, const RowMaps& maps,
                                                int threads);

#ifdef NUMACOMP_HAVE_CUDA
// The device backend: working image in device memory of the current device, CUDA kernels, host
// staging in pinned memory (collectives/cuda/device_backend.cpp). Dense pieces in the working
// format only (the executor refuses other options for it).
std::unique_ptr<PixelBackend> make_device_backend(const CompositeOptions& o, const WireFormat& wire,
                                                  std::int64_t width, std::int64_t height);
#endif

}  // namespace numacomp
