// The engine: executes a Plan over a Transport. One Compositor per (communicator, image
// description, options); it builds the plan and allocates every buffer once, then composites any
// number of frames without allocating.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "collectives/sparse.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/region.hpp"
#include "runtime/sanitize.hpp"
#include "transport/transport.hpp"

namespace numacomp {

struct CompositeOptions {
  Mode mode = Mode::z;
  ColorFormat precision = ColorFormat::rgba32f;  // format composited
  Strategy strategy{};
  std::vector<int> order;  // visibility order, front to back; empty = 0, 1, ..., P-1
  int root = 0;
  bool gather = true;  // false: leave the result distributed, each rank holding owned()
  // auto | mpi | shm; empty means Config::environment().transport (NUMACOMP_TRANSPORT).
  std::string transport;

  // --- What travels (docs/SPARSE.md). The defaults send every pixel at the working precision.
  // sparse: a header per piece, then only its active pixels in runs (or the piece dense when that
  // is smaller); ranks whose valid region misses a piece send an empty header and no pixels.
  Encoding encoding = Encoding::dense;
  // Colour precision of everything that leaves a rank (fold, rounds, gather); unset = precision.
  // It may be narrower than precision (e.g. composite in rgba32f, send rgba16f or rgba8); every
  // rank's own input is rounded to it on load too, so results do not depend on which rank keeps
  // which pixel, and in z mode equal the reference at that precision.
  std::optional<ColorFormat> wire_color;
  // z and depth mode: depth on the wire. u16 / u24 quantise [depth_near, depth_far], which the
  // caller must state (input depths outside it are an error); fragments at one pixel whose depths
  // are equal or at least one step (far - near) / (2^bits - 2) apart keep their winner (see
  // DepthCodec). Results then carry the quantised depth.
  DepthWire wire_depth = DepthWire::f32;
  double depth_near = 0, depth_far = 0;
  // z mode: every fragment has alpha 1, so colour travels as RGB (alpha is rebuilt from depth).
  // An input fragment with another alpha is an error.
  bool opaque = false;
  // Deal image rows round-robin over the final pieces (see interleaved_rows), so clustered active
  // pixels spread evenly over the ranks; the gather puts the rows back.
  bool interleave = false;
  // NaN or infinite colour/alpha in an input: an error naming the rank and pixel count (off), or
  // replaced in a private copy of the input by the given rule (runtime/sanitize.hpp).
  Sanitize sanitize = Sanitize::off;
  // z and depth mode: input depths at or beyond this value are background, like NaN (a
  // renderer's cleared depth buffer, 1 in OpenGL's window coordinates, needs no staging pass).
  // The result gives background depth +infinity. NaN is an error.
  float far_depth = kEmptyDepth;

  // Threads this rank composites with (large loads, blends and gathers are split among them; the
  // bytes do not depend on it). 0: NUMACOMP_THREADS, else the processing units of the process's
  // CPU binding shared among the ranks of its host bound to them (1 when oversubscribed).
  int threads = 0;

  // --- Topology (collectives/schedule.hpp). With locality, the machine's PCIe/NVLink tree (read
  // with hwloc, or topology_file / NUMACOMP_TOPOLOGY) orders the ranks as its leaves left to right
  // in z and depth mode, so the first rounds, which move the most pixels, stay under one switch,
  // and `auto` picks k bottom-up. Depth ties then resolve in that order.
  bool locality = false;
  std::string topology_file;
};

struct FrameStats {
  double composite_ms = 0;  // fold plus radix-k rounds, this rank
  double gather_ms = 0;     // collecting the result on the root, this rank
  std::uint64_t bytes_sent = 0;
  // Sparse accounting (like bytes_sent, a memory peer counts what it reads):
  std::uint64_t active_pixels = 0;       // active pixels of this rank's input (in its region)
  std::uint64_t pixels_sent = 0;         // pixels moved: active ones of sparse pieces, all of dense
  std::uint64_t blended_pixels = 0;      // incoming pixels this rank blended (fold and rounds)
  std::uint64_t max_blended_pixels = 0;  // local: = blended_pixels; reduced: max over ranks
};

class Compositor {
 public:
  // Collective over comm. Every rank must pass the same options and image size; a mismatch or
  // invalid option throws the same Error on every rank. The communicator is duplicated.
  Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height, const CompositeOptions& opts);
  ~Compositor();
  Compositor(const Compositor&) = delete;
  Compositor& operator=(const Compositor&) = delete;

  // Collective. `input` is this rank's partial image in any colour format, with depth in z and
  // depth mode (depth NaN counts as empty; depth mode ignores colour, which may be null). It is
  // never modified. `output`: with gather, a full-size image (any colour format) on the root,
  // ignored elsewhere (pass an empty view); without gather, a full-size image on every rank of
  // which only owned_pixels() is written. Depth mode needs a depth plane in the output (its colour
  // is written empty). The output is written only after every rank has validated its arguments.
  FrameStats composite(const ConstImageView& input, const ImageView& output);
  // The same, with this rank's valid region: pixels outside `valid` are empty and never read.
  // `input` is either full-size or exactly valid.w x valid.h (the region's pixels only, like an
  // EXR data window). The rectangle may be empty, and differ per rank and per frame.
  FrameStats composite(const ConstImageView& input, const ImageView& output, const Rect& valid);

  // The working image, in the memory the transport exposes to peers, lent to the caller: draw this
  // rank's partial image into it (colour in the working precision, depth in z and depth mode; no
  // colour buffer in depth mode) and pass it to composite() as the input. Compositing then starts
  // without copying the image: loading only checks and canonicalises it where it lies. Collective
  // use rules: draw only between composite() calls (peers read this memory during one), and draw
  // every frame anew, since composite() leaves its contents undefined. Throws Error with
  // interleave, whose working rows are not in image order.
  ImageView framebuffer();

  const Plan& plan() const { return plan_; }
  const CompositeOptions& options() const { return opts_; }
  ImageDesc working_desc() const { return work_.desc(); }
  std::string_view transport_name() const { return transport_->name(); }
  // The range of the working image this rank holds after composite() (empty if folded away).
  // Without interleaving working and image pixels coincide.
  Range owned() const;
  // The image pixels that owned() stands for, in increasing order (one range without
  // interleaving, one per row piece with it): what a distributed composite writes.
  std::vector<Range> owned_pixels() const;
  const WireFormat& wire() const { return wire_; }
  MPI_Comm comm() const { return comm_; }
  int threads() const { return threads_; }

 private:
  void validate_frame(const ConstImageView& input, const ImageView& output,
                      const Rect& valid) const;
  std::int64_t load_input(const ConstImageView& input, const Rect& valid);
  void run_fold();
  void run_round(int r);
  void gather(const ImageView& output);
  void gather_dense(const ImageView& output, bool with_depth, ColorFormat out_fmt);
  void write_owned(const ImageView& output);
  // blend_piece and decode_piece, a large dense piece split among the threads.
  std::int64_t blend(const PieceView& v, Range r, bool incoming_front);
  void decode(const WireFormat& g, const PieceView& v, Range r, const ImageView& out,
              bool with_depth);
  template <class F>
  void for_ranges(Range r, F&& f);
  template <class F>
  void for_parts(const WireFormat& w, const PieceView& v, Range r, F&& f);
  WireFormat result_wire(bool with_depth) const;

  // Piece exchange (see compositor.cpp).
  PieceHeader& header_slot(int slot) { return headers_[slot]; }
  int round_slot(int r, int member) const { return 1 + r * kmax_ + member; }
  int gather_slot() const { return 1 + plan_.rounds() * kmax_; }
  void send_piece(int peer, int tag, const PieceHeader& h, Range x, const WireFormat& w);
  // The receives of one incoming piece: its header (sparse) and up to three payload parts.
  struct Incoming {
    Transport::Request header = -1;
    Transport::Request parts[3] = {-1, -1, -1};
    int count = 0;
  };
  void post_payload(int peer, int tag, const PieceHeader& h, const WireFormat& w, std::byte* runs,
                    std::byte* color, std::byte* depth, Incoming& in);
  void wait_payload(Incoming& in);
  // The receives of group member (rounds) or rank (gather) i.
  Incoming& incoming(int i) { return incoming_[static_cast<std::size_t>(i)]; }
  PieceView peer_piece(int peer, int slot, Range x, const WireFormat& w, std::uint64_t stage);
  void check_header(const PieceHeader& h, Range x, const WireFormat& w, int peer) const;

  // Progress stages published to memory peers, unique per frame (see compositor.cpp).
  std::uint64_t stage_base() const { return frame_ * (plan_.k.size() + 3); }
  std::uint64_t stage_fold() const { return stage_base() + 1; }
  std::uint64_t stage_round(int r) const {
    return stage_base() + 2 + static_cast<std::uint64_t>(r);
  }
  std::uint64_t stage_gather() const { return stage_base() + 2 + plan_.k.size(); }

  // A peer's exposed memory, same layout as ours.
  Planes peer_planes(int peer) const;
  const RunWord* peer_runs(int peer) const {
    return reinterpret_cast<const RunWord*>(transport_->peer_memory(peer) + runs_offset_);
  }
  const PieceHeader* peer_headers(int peer) const {
    return reinterpret_cast<const PieceHeader*>(transport_->peer_memory(peer) + headers_offset_);
  }

  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, size_ = 1;
  std::int64_t width_ = 0, height_ = 0;
  CompositeOptions opts_;
  Plan plan_;
  std::unique_ptr<Transport> transport_;
  WireFormat wire_;
  DepthCodec codec_;
  // Interleaving: working row v holds image row rows_[v]; image row y is working row row_of_[y].
  // Both empty without interleaving.
  std::vector<std::int64_t> rows_, row_of_;
  // This rank's image in the working format, inside the transport's exposed memory, which holds
  // (each on a cache line): colour plane, depth plane, runs plane (sparse), piece headers.
  ImageView work_;
  Planes planes_;
  RunWord* runs_ = nullptr;
  PieceHeader* headers_ = nullptr;
  std::size_t depth_offset_ = 0, runs_offset_ = 0, headers_offset_ = 0;
  int kmax_ = 1;          // largest group
  ValidMask valid_;       // which working pixels hold data this frame
  bool mapped_ = false;   // some peer reads our memory in place
  bool barrier_ = false;  // some rank maps a peer: frames end with a barrier
  std::uint64_t frame_ = 0;
  Image sanitized_;  // the sanitised copy of a bad input (CompositeOptions::sanitize)
  std::vector<std::vector<std::byte>> inbox_;    // receive buffers, one per other group member
  std::vector<PieceHeader> in_headers_;          // headers of message peers (one per rank)
  std::vector<Incoming> incoming_;               // receives in flight, one per group member or rank
  std::uint64_t pixels_sent_ = 0, blended_ = 0;  // this frame
  int threads_ = 1;
};

// Maximum over ranks of the timing fields and max_blended_pixels, sum of the counts (collective).
FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local);

}  // namespace numacomp
