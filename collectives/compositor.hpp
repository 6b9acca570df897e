// The engine: executes a Plan over a Transport, on images in host memory or, built with CUDA, in
// GPU memory (CompositeOptions::device). One Compositor per (communicator, image description,
// options); it builds the plan and allocates every buffer once, then composites any number of
// frames without allocating. The plan walk (fold, rounds, gather, validation, errors) exists
// once; where the pixels live and how they are blended is a pixel backend
// (collectives/backend.hpp).
#pragma once

#include <mpi.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "collectives/sparse.hpp"
#include "runtime/config.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/region.hpp"
#include "runtime/sanitize.hpp"
#include "transport/transport.hpp"

namespace numacomp {

class PixelBackend;
class HostMax;
struct ExposedLayout;

// Where the images are and the compositing runs. cpu: host memory. gpu (built with CUDA): the
// current CUDA device's memory, input and working image there, output in device or host memory;
// when numacomp was built without CUDA or some rank has no usable GPU, every rank composites on
// the CPU instead and device_note() says why. automatic: the GPU when every rank has a usable one
// and the options allow it, else the CPU, silently. Ask Compositor::device() where to put the
// images.
enum class Device : std::uint8_t { cpu, gpu, automatic };
std::string_view to_string(Device d);
Device parse_device(std::string_view s);  // "cpu" | "gpu" | "auto"

struct CompositeOptions {
  Mode mode = Mode::z;
  ColorFormat precision = ColorFormat::rgba32f;  // format composited
  Strategy strategy{};
  std::vector<int> order;  // visibility order, front to back; empty = 0, 1, ..., P-1
  int root = 0;
  bool gather = true;  // false: leave the result distributed, each rank holding owned()
  // auto | mpi | shm, and on the GPU cuda; empty means the Config's transport (NUMACOMP_TRANSPORT).
  // On the GPU, auto maps the device memory of every same-host peer whose GPU can reach ours with
  // CUDA IPC and stages the others through host memory over MPI; cuda makes an unmappable
  // same-host peer an error; mpi and shm stage every peer. A CPU fallback takes cuda as auto.
  std::string transport;
  Device device = Device::cpu;

  // --- What travels (docs/SPARSE.md). The defaults send every pixel at the working precision.
  // sparse: a header per piece, then only its active pixels in runs (or the piece dense when that
  // is smaller); ranks whose valid region misses a piece send an empty header and no pixels.
  // On the GPU, sparse is activity a tile at a time (TileMask, runtime/image.hpp): the engine finds
  // the empty tiles of an input it copies, a renderer drawing into the lent framebuffer flags them
  // (framebuffer_tiles()), and the one pass, the rounds and the gather read no pixel of a rank's
  // empty tile (pieces that travel as messages go whole).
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
  // Deal image rows round-robin over the final pieces, in blocks of interleave_block rows (a few
  // rows of a large image, one of a small one; see interleaved_rows), so clustered active pixels
  // spread evenly over the ranks; the gather puts the rows back.
  bool interleave = false;
  // NaN or infinite colour/alpha in an input: an error naming the rank and pixel count (off), or
  // replaced in a private copy of the input by the given rule (runtime/sanitize.hpp).
  Sanitize sanitize = Sanitize::off;
  // z and depth mode: input depths at or beyond this value are background, like NaN (a
  // renderer's cleared depth buffer, 1 in OpenGL's window coordinates, needs no staging pass).
  // The result gives background depth +infinity. NaN is an error.
  float far_depth = kEmptyDepth;

  // With gather: the root's output lives in the memory the transport exposes, lent to the caller
  // (Compositor::result_buffer), so that each rank that maps the root writes its own part of the
  // result there itself, all of them at once, instead of the root copying every part in turn. The
  // root must then pass that buffer (or its colour or depth plane alone) as the output. Host memory
  // only; without gather it is an error.
  bool lend_result = false;

  // Several results, each gathered onto a root of its own (a tiled display): the working rows are
  // dealt, in order, into consecutive bands of parts[i].rows rows, and band i lands on
  // parts[i].root as an image of width x parts[i].rows (the output passed there, or its
  // result_buffer() with lend_result), in one collective for all of them. A rank roots at most
  // one part, and the parts' rows add up to the image's height. Empty: one result, on `root`.
  // With gather, on the CPU, not with interleave.
  struct Part {
    std::int64_t rows = 0;
    int root = 0;
  };
  std::vector<Part> parts;
  // Working row v holds image row row_order[v] (a permutation of the image's rows; empty: row v),
  // so that a part can collect rows from anywhere in the input: a tile of a framebuffer C tiles
  // wide is a band when the framebuffer is read as an image C times as high, of one tile's width.
  // Without parts the gathered result is in image order again. On the CPU, not with interleave.
  std::vector<std::int64_t> row_order;

  // Threads this rank composites with (large loads, blends and gathers are split among them; the
  // bytes do not depend on it). 0: NUMACOMP_THREADS, else the processing units of the process's
  // CPU binding shared among the ranks of its host bound to them (1 when oversubscribed).
  int threads = 0;

  // On the GPU, where every rank maps every other's device memory and all of them share one
  // device (they take turns on it, so spreading the plan's blends over them adds only switches
  // and waits): the root runs the whole plan in one pass that reads every rank's pixels where they
  // lie and writes the result (PlanProgram, collectives/plan.hpp), byte for byte the rounds'
  // result. The other ranks only stage their input (none for a lent framebuffer). With gather and
  // up to 16 ranks; false: the rounds, as between GPUs.
  bool one_pass = true;

  // On the CPU, over-mode rgba32f frames (any wire colour format, input in rgba32f) of at
  // least this many pixels among ranks that all map each other's memory (one host) and whose
  // first round writes no output: the pixels a rank's first blend reads of its own input are not
  // read by the load but looked at (finite colour, -0, activity) by the blend's kernel as it
  // blends them, so they are read from memory once; an agreement of every rank on what it found
  // then follows the first round. The errors are those of checking in the load. 0: every such
  // frame; negative: none.
  std::int64_t check_in_first_blend = std::int64_t{1} << 18;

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
  // The whole call, this rank; reduced: the slowest rank's (not the sum of the two maxima, which
  // come from different ranks where the root blends while the others wait).
  double frame_ms = 0;
  std::uint64_t bytes_sent = 0;
  // Sparse accounting (like bytes_sent, a memory peer counts what it reads):
  std::uint64_t active_pixels = 0;       // active pixels of this rank's input (in its region)
  std::uint64_t pixels_sent = 0;         // pixels moved: active ones of sparse pieces, all of dense
  std::uint64_t blended_pixels = 0;      // incoming pixels this rank blended (fold and rounds)
  std::uint64_t max_blended_pixels = 0;  // local: = blended_pixels; reduced: max over ranks
};

// Collective: the device a Compositor with these options would composite on (cpu or gpu), by the
// rule of Device; `note` (if given) gets why an asked-for GPU is not used ("" otherwise). Every
// rank gets the same answer. The GPU composites z, over and depth mode, dense at the working
// precision (no sparse encoding, narrower wire formats, opaque colour or interleaving, far depth
// +infinity, full-image valid regions); sanitising happens before the upload (sanitized_input).
// Where every rank has a usable GPU, device gpu with other options throws CollectiveError and
// automatic takes the CPU.
Device resolve_device(MPI_Comm comm, const CompositeOptions& opts, std::string* note = nullptr);

// How a Compositor's working rows map to the rows of its input and output (set up once, shared
// with its pixel backend). Working row v holds image row rows[v] and image row y is working row
// row_of[y] (interleave, a row order; both empty without either); out_rows[v] is the row of its
// result that working row v is written to (rows with one result, the row within its band with
// result parts; empty: v).
struct RowMaps {
  std::vector<std::int64_t> rows, row_of, out_rows;
};

class Compositor {
 public:
  // Collective over comm. Every rank must pass the same options and image size; a mismatch or
  // invalid option throws the same Error on every rank. The communicator is duplicated. The
  // settings not in the options (transport default, virtual hosts, timeout, threads, topology
  // file) come from `config`. On the GPU, the calling thread's current CUDA device is used
  // (select_device in collectives/cuda/device.hpp binds the usual one per rank).
  Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height, const CompositeOptions& opts,
             const Config& config = Config::environment());
  ~Compositor();
  Compositor(const Compositor&) = delete;
  Compositor& operator=(const Compositor&) = delete;

  // Collective. `input` is this rank's partial image in any colour format, with depth in z and
  // depth mode (depth NaN counts as empty; depth mode ignores colour, which may be null), in the
  // memory of device(). It is never modified. On the GPU the output may be in device or host
  // memory; the engine's work is ordered after the caller's on the legacy default stream, work on
  // other streams that writes the input must be complete, and the call returns when the output is
  // written. `output`: with gather, a full-size image (any colour format) on the root,
  // ignored elsewhere (pass an empty view); without gather, a full-size image on every rank of
  // which only owned_pixels() is written. Depth mode needs a depth plane in the output (its colour
  // is written empty). The output is written only after every rank has validated its arguments.
  FrameStats composite(const ConstImageView& input, const ImageView& output);
  // The same, with this rank's valid region: pixels outside `valid` are empty and never read.
  // `input` is either full-size or exactly valid.w x valid.h (the region's pixels only, like an
  // EXR data window). The rectangle may be empty, and differ per rank and per frame. On the CPU
  // and without sanitize, a full-size input may also have rows at a pitch: an input `height` rows
  // high and wider than the image is read as rows of input.width pixels, of which the first
  // `width` are the image's (a tile of a larger framebuffer, read in place); only those are read,
  // so the last row may end after them.
  FrameStats composite(const ConstImageView& input, const ImageView& output, const Rect& valid);
  // Collective, in place of composite() on a rank that cannot composite this frame (its caller
  // found a problem the other ranks do not know of): the rank takes part as one whose input failed
  // to load with `reason`, so every rank's call of this frame throws the same CollectiveError, the
  // lowest failing rank's message, and no output is written. Never returns. Lets a layer above
  // skip an agreement of its own in frames where nothing changed: the rank where something did
  // changes the frame's outcome on every rank instead.
  [[noreturn]] void abstain(const std::string& reason);

  // The working image, in the memory the transport exposes to peers, lent to the caller: draw this
  // rank's partial image into it (colour in the working precision, depth in z and depth mode; no
  // colour buffer in depth mode) and pass it to composite() as the input. Compositing then starts
  // without copying the image: loading only checks and canonicalises it where it lies. Collective
  // use rules: draw only between composite() calls (peers read this memory during one), and draw
  // every frame anew, since composite() leaves its contents undefined. On the GPU it is device
  // memory (the memory peers map over CUDA IPC): a render kernel draws there, and the load only
  // checks it and maps NaN depth to +infinity in place (with the one pass it is read as it is).
  // Throws Error with interleave or a row order, whose working rows are not in image order.
  ImageView framebuffer();
  // On the GPU with the sparse encoding: the lent framebuffer's tile activity (device memory,
  // exposed with it; TileMask, runtime/image.hpp). A renderer drawing into framebuffer() writes 0
  // for each tile it leaves empty and 1 for the others; compositing the framebuffer then reads
  // the pixels of the tiles flagged 1 only, and takes the others as empty whatever they hold.
  // Every tile is flagged 1 at construction; composite() leaves the flags undefined, as it leaves
  // the framebuffer, so draw them every frame with it. Throws Error elsewhere (on the CPU the
  // sparse encoding finds the active pixels itself).
  TileMask framebuffer_tiles();

  // With CompositeOptions::lend_result, on the root: the output image in exposed memory (the
  // working precision, with a depth plane in z and depth mode), allocated once. Passed to
  // composite() as the output (whole, or without its depth plane, or its depth plane alone in
  // depth mode), every rank that maps the root writes its own part of the result into it; other
  // outputs are gathered as usual. It holds the result from the return of composite() until the
  // next composite() call. With parts, on each part's root, that part's width x rows. Empty on
  // other ranks and without lend_result.
  ImageView result_buffer() const { return result_; }

  const Plan& plan() const { return plan_; }
  const CompositeOptions& options() const { return opts_; }
  // Where this compositor runs (cpu or gpu) and, for a GPU asked for but not used, why.
  Device device() const { return opts_.device; }
  const std::string& device_note() const { return device_note_; }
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
  // Whether frames run as one pass on the root (CompositeOptions::one_pass; the same on every
  // rank).
  bool one_pass() const { return one_pass_; }

 private:
  void validate_frame(const ConstImageView& input, const ImageView& output,
                      const Rect& valid) const;
  Range first_blend() const;
  std::optional<Range> packed_before(int r) const;
  std::optional<Range> packed_by_load() const;
  void run_fold();
  // Round r; its last blend may write this rank's result into `output` (result_destination).
  void run_round(int r, const ImageView& output);
  // What this rank's output, if it is a root, wants of the gather (with depth, colour format,
  // device memory, lent; zeros elsewhere); root_info(p): part p's root's four values.
  void root_output_info(const ImageView& output, int* mine) const;
  const int* root_info(int p) const;
  // Where the last blend of round r (over `mine`) may write this rank's result at once: the root's
  // output (on the root), or its lent result (on ranks that map the root), when the result holds
  // the working bytes as they are; none otherwise.
  std::optional<ImageView> result_destination(int r, Range mine, const ImageView& output);
  void gather(const ImageView& output);
  // The root's side of the gather of part p (this rank's) into `output`.
  void gather_root(int p, const ImageView& output, const int* info);
  // Whether `output` (on the root) is result_buffer(), whole or in part.
  bool lent_output(const ImageView& output) const;
  // The lent result of part p in the exposed memory at `base` (the root's own, or the root's as a
  // mapped peer maps it, to write its part there), with or without each plane.
  ImageView result_at(std::byte* base, int p, bool with_colour, bool with_depth) const;
  // The results: part p is working range part_ranges_[p], gathered onto part_root(p).
  int part_root(int p) const {
    return opts_.parts.empty() ? opts_.root : opts_.parts[static_cast<std::size_t>(p)].root;
  }
  std::int64_t part_rows(int p) const {
    return opts_.parts.empty() ? height_ : opts_.parts[static_cast<std::size_t>(p)].rows;
  }
  // After the first round of a frame that checks the first blend's pixels there: every rank
  // agrees on those checks (an error is the one loading `in` whole gives).
  void agree_on_first_blend(const ConstImageView& in, const Rect& valid, std::int64_t& active);
  // After a frame that failed on every rank: this rank's stage set to the frame's last, then a
  // barrier, so no rank starts the next frame before every stage is.
  void end_failed_frame();
  // The error loading `in` whole gives ("" when none).
  std::string load_error(const ConstImageView& in, const Rect& valid);
  // The frame as one pass on the root (CompositeOptions::one_pass); `input` staged by every rank.
  void run_one_pass(const ImageView& output);
  void write_owned(const ImageView& output);
  WireFormat result_wire(bool with_depth) const;

  // Piece exchange (see compositor.cpp).
  PieceHeader& header_slot(int slot) { return headers_[slot]; }
  int round_slot(int r, int member) const { return 1 + r * kmax_ + member; }
  int gather_slot(int part = 0) const { return 1 + plan_.rounds() * kmax_ + part; }
  bool maps(int peer) const { return transport_->maps_memory(peer); }
  // Sends an encoded piece whose bytes the backend staged (outgoing) and flushed.
  void send_piece(int peer, int tag, const PieceView& v, const WireFormat& w);
  // The receives of one incoming piece: its header (sparse) and up to three payload parts.
  struct Incoming {
    Transport::Request header = -1;
    Transport::Request parts[3] = {-1, -1, -1};
    int count = 0;
  };
  void post_payload(int peer, int tag, const PieceHeader& h, const WireFormat& w, std::byte* runs,
                    std::byte* color, std::byte* depth, Incoming& in);
  void post_payload(int peer, int tag, const PieceView& at, const WireFormat& w, Incoming& in);
  void wait_payload(Incoming& in);
  // The receives of group member (rounds) or rank (gather) i.
  Incoming& incoming(int i) { return incoming_[static_cast<std::size_t>(i)]; }
  PieceView peer_piece(int peer, int slot, Range x, const WireFormat& w, std::uint64_t stage);
  // A received piece in receive buffer `slot`, made readable by the backend.
  PieceView inbox_piece(int slot, const PieceHeader& h, Range x);
  void check_header(const PieceHeader& h, Range x, const WireFormat& w, int peer) const;
  void check_runs(const PieceView& v, Range x) const;
  // Stages are published after the backend's work is complete.
  void publish(std::uint64_t stage);

  // Progress stages published to memory peers, unique per frame (see compositor.cpp).
  std::uint64_t stage_base() const { return frame_ * (plan_.k.size() + 4); }
  std::uint64_t stage_fold() const { return stage_base() + 1; }
  std::uint64_t stage_round(int r) const {
    return stage_base() + 2 + static_cast<std::uint64_t>(r);
  }
  std::uint64_t stage_read() const { return stage_base() + 2 + plan_.k.size(); }
  std::uint64_t stage_gather() const { return stage_base() + 3 + plan_.k.size(); }
  // Whether some root's result wire lays colour out in wider slots than the rounds' wire (the
  // alpha an opaque scene's gather restores), and the wait that makes writing them safe.
  bool result_slots_differ() const;
  void await_readers();

  // A peer's exposed memory, same layout as ours.
  Planes peer_planes(int peer) const;
  const RunWord* peer_runs(int peer) const;
  const PieceHeader* peer_headers(int peer) const;

  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, size_ = 1;
  std::int64_t width_ = 0, height_ = 0;
  CompositeOptions opts_;
  std::string device_note_;
  Plan plan_;
  std::unique_ptr<Transport> transport_;
  std::unique_ptr<PixelBackend> backend_;
  std::unique_ptr<ExposedLayout> layout_;
  WireFormat wire_;
  DepthCodec codec_;
  // How working rows map to input and output rows (RowMaps above).
  RowMaps maps_;
  std::vector<Range> part_ranges_;  // the working pixels of each result part
  int my_part_ = -1;                // the part this rank is the root of, or -1
  // What each root's gather_root needs, 4 values a rank with parts (the one root's 4 without).
  std::vector<int> root_info_;
  bool wrote_result_ = false;  // this frame's last blend wrote this rank's result
  // This rank's image in the working format, inside the transport's exposed memory (layout_).
  ImageView work_;
  Planes planes_;
  RunWord* runs_ = nullptr;
  ImageView result_;  // the lent result (a part's root, lend_result)
  // The header slots: in the exposed memory on the host (mapped peers read them), in host_headers_
  // on the device (its pieces are dense, so peers never read them).
  PieceHeader* headers_ = nullptr;
  std::vector<PieceHeader> host_headers_;
  int kmax_ = 1;            // largest group
  bool mapped_ = false;     // some peer reads our memory in place
  bool agreement_ = false;  // frames end with an error agreement of every rank (a barrier)
  // The frame's loads need no agreement of their own: the root plan among ranks that all map
  // each other, on the CPU, one result (see the constructor).
  bool lone_load_ = false;
  // Frames check the first blend's own pixels in that blend
  // (CompositeOptions::check_in_first_blend).
  bool defer_check_ = false;
  const std::string* abstain_ = nullptr;  // during abstain(): the reason this rank's load fails
  // The agreements' reductions through shared memory where every rank maps every other (null:
  // MPI_Allreduce).
  std::unique_ptr<HostMax> host_max_;
  std::uint64_t frame_ = 0;
  Image sanitized_;              // the sanitised copy of a bad input (CompositeOptions::sanitize)
  std::size_t inbox_bytes_ = 0;  // size of each receive buffer
  std::vector<PieceHeader> in_headers_;          // headers of message peers (one per rank)
  std::vector<Incoming> incoming_;               // receives in flight, one per group member or rank
  std::vector<PieceView> outgoing_;              // staged pieces of a round, one per group member
  std::uint64_t pixels_sent_ = 0, blended_ = 0;  // this frame
  int threads_ = 1;
  // One pass (CompositeOptions::one_pass): taken by every rank alike, the plan's blends per pixel,
  // this frame's staged input, the planes the root's pass reads (by rank).
  bool one_pass_ = false;
  PlanProgram program_;
  Planes staged_;
  Encoding pieces_ = Encoding::dense;  // how pieces travel (the GPU's are dense)
  std::vector<Planes> pass_sources_;
};

// Maximum over ranks of the timing fields and max_blended_pixels, sum of the counts (collective).
FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local);

}  // namespace numacomp
