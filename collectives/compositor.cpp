#include "collectives/compositor.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>

#include "collectives/schedule.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"
#include "runtime/hosts.hpp"
#include "runtime/topology.hpp"

namespace numacomp {

// Execution of a plan. Each rank's working image lives in memory its transport exposes. A group
// member is reached one of two ways, chosen per pair by the transport:
//  - messages: this rank posts receives of its kept piece from the member and sends the member its
//    piece, then blends the received copies;
//  - mapped memory: this rank reads its kept piece straight out of the member's exposed memory and
//    blends it in the same pass (no copy, no message).
// Before a piece leaves a rank it is encoded in place (collectives/sparse.hpp): made valid where
// the rank's valid region left it stale, narrowed to the wire format, and with Encoding::sparse
// compacted to its active pixels with run words in the runs plane at the piece's offset. A sparse
// piece for a memory peer in the working format (no narrowing) is not compacted: only its run
// words are written, and the peer blends each run straight from its own pixel positions. With the
// default options (dense, wire format = working format) encoding does nothing and pieces move
// exactly as they lie in the working image.
//
// Messages. Dense pieces have sizes both sides know: colour and depth messages. Sparse pieces send
// a 32-byte header first, then only the non-empty parts (runs, colour, depth); the receiver posts
// the payload receives once the header is in, and a piece with nothing active is the header alone.
//
// Memory peers synchronise through progress stages (Transport::publish/await). Within a frame,
// stage_fold: a fold sender's image is encoded; stage_round(r): the member's round-r pieces are
// encoded (and its header slots written); stage_gather: its result is encoded for the root. A
// reader of round r awaits the member's stage_round(r). The ranges are safe without further
// locking: in round r a rank writes (encodes) only the pieces it gives away and, while blending,
// only its kept piece; peers read only their own kept pieces from it, which are disjoint from
// each other and from ours; round r+1 writes inside the round-r kept piece, which no peer read in
// round r. (What a peer reads of a piece, compacted or in place, lies inside the piece's range and
// its runs; each piece has one reader, so whether it is compacted is decided per piece.) The root
// receives a message peer's result into its own planes only once that result exists, which needs
// every rank that took part of its range from the root to have finished that round's reading.
// A barrier (of every rank, when any rank maps a peer) ends each frame, so no rank's next
// load overwrites memory a peer (or the gathering root) is still reading.

namespace {

// Tags on the compositor's private communicator: four per exchange (header, runs, colour, depth):
// the fold 0..3, the gather 4..7, round r 8 + 4r ... (all far below the MPI minimum of 32767).
constexpr int kFoldTag = 0;
constexpr int kGatherTag = 4;
int round_tag(int r) {
  return 8 + 4 * r;
}
enum Part { kHeader = 0, kRuns = 1, kColor = 2, kDepth = 3 };

// Regions below this many pixels stay on one thread: a parallel region costs microseconds.
constexpr std::int64_t kParallelPixels = 1 << 16;

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::span<std::byte> bytes_of(void* p, std::size_t n) {
  return {static_cast<std::byte*>(p), n};
}
std::span<const std::byte> cbytes_of(const void* p, std::size_t n) {
  return {static_cast<const std::byte*>(p), n};
}

std::size_t up64(std::size_t x) {
  return (x + 63) / 64 * 64;
}

// A string every rank must agree on for the compositor to be well defined.
std::string fingerprint(std::int64_t w, std::int64_t h, const CompositeOptions& o) {
  // Appended word by word (GCC 12 warns falsely about chains of literal + temporary string).
  std::string s;
  auto add = [&s](std::string_view word) {
    if (!s.empty()) s += ' ';
    s += word;
  };
  add(std::to_string(w));
  add(std::to_string(h));
  add(to_string(o.mode));
  add(to_string(o.precision));
  add(o.strategy.to_string());
  add("root");
  add(std::to_string(o.root));
  add(o.gather ? "gather" : "distributed");
  add("transport");
  add(o.transport);
  add(to_string(o.encoding));
  add("wire");
  add(o.wire_color ? to_string(*o.wire_color) : "=");
  add(to_string(o.wire_depth));
  add("range");
  add(std::to_string(std::bit_cast<std::uint64_t>(o.depth_near)));
  add(std::to_string(std::bit_cast<std::uint64_t>(o.depth_far)));
  add(o.opaque ? "opaque" : "-");
  add(o.interleave ? "interleave" : "-");
  add(o.locality ? "locality" : "-");
  add(o.topology_file);
  add("sanitize");
  add(to_string(o.sanitize));
  add("far");
  add(std::to_string(std::bit_cast<std::uint32_t>(o.far_depth)));
  add("order");
  for (int r : o.order) add(std::to_string(r));
  return s;
}

// Copies colour only (depth planes untouched) for pixels [b, e) between two planes of one size.
void convert_color(ColorFormat from, const std::byte* src, ColorFormat to, std::byte* dst,
                   std::int64_t w, std::int64_t h, std::int64_t b, std::int64_t e) {
  convert(ConstImageView(ImageDesc{w, h, from, false}, src, nullptr),
          ImageView(ImageDesc{w, h, to, false}, dst, nullptr), b, e);
}

void check_options(const CompositeOptions& o) {
  if (std::isnan(o.far_depth))
    throw Error("far depth is NaN; background lies at or beyond a depth, +infinity by default");
  if (o.wire_color && bytes_per_pixel(*o.wire_color) > bytes_per_pixel(o.precision))
    throw Error("wire colour format " + std::string(to_string(*o.wire_color)) +
                " is wider than the compositing precision " + std::string(to_string(o.precision)) +
                "; it would only add bytes");
  if (o.opaque && o.mode != Mode::z)
    throw Error("opaque applies to z mode (colour without alpha, next to depth); mode is " +
                std::string(to_string(o.mode)));
  if (o.wire_depth != DepthWire::f32) {
    if (o.mode == Mode::over)
      throw Error("wire depth " + std::string(to_string(o.wire_depth)) +
                  " was asked for, but over mode sends no depth");
    if (!(std::isfinite(o.depth_near) && std::isfinite(o.depth_far) && o.depth_near < o.depth_far))
      throw Error("wire depth " + std::string(to_string(o.wire_depth)) +
                  " quantises a stated depth range: depth_near < depth_far, both finite (got [" +
                  std::to_string(o.depth_near) + ", " + std::to_string(o.depth_far) + "])");
  }
}

}  // namespace

Compositor::Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height,
                       const CompositeOptions& opts)
    : width_(width), height_(height), opts_(opts) {
  const Config& env = Config::environment();
  if (opts_.transport.empty()) opts_.transport = env.transport;
  MPI_Comm_dup(comm, &comm_);
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  try {
    // Locality (seed paper 4.1): the machine's tree orders the ranks and picks k bottom-up. In over
    // mode the caller's visibility order stands (correctness first) and only k follows the tree.
    std::vector<int> order = opts.order, k_topology;
    if (opts.locality) {
      TopologyConfig tc = TopologyConfig::from(env);
      if (!opts.topology_file.empty()) tc.xml_file = opts.topology_file;
      const Topology topo = discover_topology(comm_, tc);
      if (order.empty() && opts.mode != Mode::over) order = locality_order(topo);
      if (opts.strategy.kind == Strategy::Kind::automatic)
        k_topology = choose_k_bottom_up(topo, order.empty() ? identity_order(size_) : order, size_);
    }
    agree(comm_, [&] {
      if (width < 0 || height < 0)
        throw Error("image size " + std::to_string(width) + "x" + std::to_string(height) +
                    " is negative");
      if (opts.root < 0 || opts.root >= size_)
        throw Error("root " + std::to_string(opts.root) +
                    " is not a rank of this communicator (0.." + std::to_string(size_ - 1) + ")");
      if (opts_.transport != "auto" && opts_.transport != "mpi" && opts_.transport != "shm")
        throw Error("unknown transport '" + opts_.transport + "' (expected auto, mpi or shm)");
      check_options(opts_);
      plan_ = make_plan(size_, k_topology.empty() ? resolve_k(opts.strategy, size_) : k_topology,
                        order, width * height);
    });
    // Every rank passed its own checks; now make sure they all asked for the same thing.
    agree_on_value(comm_,
                   "the compositing setup (image size, mode, precision, strategy, root, gather, "
                   "transport, encoding, wire formats, opaque, interleave, order)",
                   fingerprint(width, height, opts_));
    opts_.order = plan_.order;
    transport_ =
        make_transport(comm_, opts_.transport, env.virtual_hosts, env.timeout_s, env.log_transport);
  } catch (...) {
    transport_.reset();
    MPI_Comm_free(&comm_);
    throw;
  }
  threads_ = compositing_threads(comm_, opts_.threads > 0 ? opts_.threads : env.threads);
  mapped_ = transport_->maps_any_memory();
  // The end-of-frame barrier is collective: every rank takes part when any rank maps a peer (with
  // several hosts some ranks map nobody, yet their partners on other hosts still wait in it).
  int any = mapped_ ? 1 : 0;
  MPI_Allreduce(MPI_IN_PLACE, &any, 1, MPI_INT, MPI_MAX, comm_);
  barrier_ = any != 0;

  wire_ = WireFormat::of(opts_.mode, opts_.precision, opts_.wire_color.value_or(opts_.precision),
                         !opts_.opaque, opts_.wire_depth);
  codec_ = DepthCodec{opts_.wire_depth, opts_.depth_near, opts_.depth_far};
  const int parts = static_cast<int>(plan_.virtual_ranks.size());
  if (opts_.interleave && parts > 1 && height_ > 1) {
    rows_ = interleaved_rows(height_, parts);
    row_of_.resize(rows_.size());
    for (std::size_t v = 0; v < rows_.size(); ++v)
      row_of_[static_cast<std::size_t>(rows_[v])] = static_cast<std::int64_t>(v);
  }
  for (const RankPlan& rp : plan_.rank)
    for (const Round& rd : rp.rounds) kmax_ = std::max(kmax_, static_cast<int>(rd.group.size()));

  // The exposed memory: colour plane, depth plane, runs plane, header slots, each on a cache line.
  const std::int64_t n = width * height;
  const ImageDesc wd{width, height, opts.precision, opts.mode != Mode::over};
  const std::size_t color_bytes = wire_.has_color ? wd.color_bytes() : 0;
  depth_offset_ = up64(color_bytes);
  runs_offset_ = up64(depth_offset_ + wd.depth_bytes());
  headers_offset_ = up64(runs_offset_ + (opts_.encoding == Encoding::sparse
                                             ? static_cast<std::size_t>(n) * sizeof(RunWord)
                                             : 0));
  const std::size_t slots = static_cast<std::size_t>(2 + plan_.rounds() * kmax_);
  std::byte* mem = transport_->expose(headers_offset_ + slots * sizeof(PieceHeader));
  work_ = ImageView(wd, mem, wd.depth ? reinterpret_cast<float*>(mem + depth_offset_) : nullptr);
  planes_ = Planes{wire_.has_color ? mem : nullptr, work_.depth()};
  runs_ = reinterpret_cast<RunWord*>(mem + runs_offset_);
  headers_ = reinterpret_cast<PieceHeader*>(mem + headers_offset_);
  in_headers_.resize(static_cast<std::size_t>(size_));
  incoming_.resize(static_cast<std::size_t>(std::max(size_, kmax_)));

  // Receive buffers for message peers, sized once: one per other group member, each holding any
  // encoding of the largest piece this rank keeps in any round; a fold receiver needs a whole
  // image. (The gather receives into the root's own working planes.)
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  std::size_t members = me.fold == RankPlan::Fold::receive ? 1 : 0;
  std::int64_t largest = me.fold == RankPlan::Fold::receive ? plan_.pixels : 0;
  for (const Round& rd : me.rounds) {
    members = std::max(members, rd.group.size() - 1);
    largest = std::max(largest, rd.pieces[static_cast<std::size_t>(rd.position)].size());
  }
  auto needs_buffers = [&] {
    if (me.fold == RankPlan::Fold::receive && !transport_->maps_memory(me.fold_peer)) return true;
    for (const Round& rd : me.rounds)
      for (int g : rd.group)
        if (g != rank_ && !transport_->maps_memory(g)) return true;
    return false;
  };
  if (!needs_buffers()) members = 0;
  inbox_.resize(members);
  for (auto& b : inbox_) b.resize(encoded_bound(wire_, largest) + 128);
}

Compositor::~Compositor() {
  transport_.reset();
  if (comm_ != MPI_COMM_NULL) MPI_Comm_free(&comm_);
}

ImageView Compositor::framebuffer() {
  if (!rows_.empty())
    throw Error("the framebuffer is not lent with interleave: its rows are not in image order");
  const ImageDesc d = work_.desc();
  return ImageView(d, wire_.has_color ? work_.color() : nullptr, work_.depth());
}

Range Compositor::owned() const {
  return plan_.rank[static_cast<std::size_t>(rank_)].result;
}

std::vector<Range> Compositor::owned_pixels() const {
  const Range x = owned();
  if (x.empty()) return {};
  if (rows_.empty()) return {x};
  std::vector<Range> out;
  for (std::int64_t at = x.begin; at < x.end;) {
    const std::int64_t row = at / width_, col = at % width_;
    const std::int64_t m = std::min(x.end - at, width_ - col);
    const std::int64_t b = rows_[static_cast<std::size_t>(row)] * width_ + col;
    out.push_back({b, b + m});
    at += m;
  }
  std::sort(out.begin(), out.end(), [](Range a, Range b) { return a.begin < b.begin; });
  return out;
}

Planes Compositor::peer_planes(int peer) const {
  const std::byte* m = transport_->peer_memory(peer);
  // Peers only read through these; Planes is shared with the writing kernels, hence the casts.
  return Planes{wire_.has_color ? const_cast<std::byte*>(m) : nullptr,
                wire_.has_depth
                    ? reinterpret_cast<float*>(const_cast<std::byte*>(m) + depth_offset_)
                    : nullptr};
}

void Compositor::validate_frame(const ConstImageView& input, const ImageView& output,
                                const Rect& valid) const {
  const ImageDesc& in = input.desc();
  if (!valid.inside(width_, height_))
    throw Error("valid region " + valid.to_string() + " is not inside the " +
                std::to_string(width_) + "x" + std::to_string(height_) + " image");
  const bool full = in.width == width_ && in.height == height_;
  const bool windowed = in.width == valid.w && in.height == valid.h;
  if (!full && !windowed)
    throw Error("input image is " + in.to_string() + " but the compositor was set up for " +
                std::to_string(width_) + "x" + std::to_string(height_) +
                (valid == Rect::full(width_, height_)
                     ? ""
                     : " (or the valid region's " + std::to_string(valid.w) + "x" +
                           std::to_string(valid.h) + ")"));
  if (wire_.has_color && in.pixels() > 0 && input.color() == nullptr)
    throw Error("input colour buffer is null");
  if (opts_.mode != Mode::over && (!in.depth || (in.pixels() > 0 && input.depth() == nullptr)))
    throw Error(std::string(to_string(opts_.mode)) +
                " mode needs a depth buffer, but the input image has none");
  const bool wants_output = opts_.gather ? rank_ == opts_.root : true;
  if (wants_output) {
    const ImageDesc& out = output.desc();
    if (out.width != width_ || out.height != height_)
      throw Error("output image is " + out.to_string() + " but the composite is " +
                  std::to_string(width_) + "x" + std::to_string(height_) +
                  (opts_.gather ? " (the root needs a full-size output)" : ""));
    if (wire_.has_color && out.pixels() > 0 && output.color() == nullptr)
      throw Error("output colour buffer is null");
    if (out.depth && out.pixels() > 0 && output.depth() == nullptr)
      throw Error("output depth buffer is null");
    if (opts_.mode == Mode::depth && !out.depth)
      throw Error("depth mode composites depth only, but the output image has no depth plane");
  }
}

std::int64_t Compositor::load_input(const ConstImageView& input, const Rect& valid) {
  valid_.reset(width_ * height_);
  if (valid.empty()) return 0;
  const bool full = input.desc().width == width_ && input.desc().height == height_;
  // Non-finite colour is looked for while the pixels are read, not in a pass of its own; when
  // there is some, require_finite names it (a second look, on the error path only). It is also
  // the error reported first when the data breaks another promise (opacity, depth range).
  const bool check = opts_.sanitize == Sanitize::off;
  // Rows, and pieces of long rows, are independent loads; large regions are shared among the
  // threads. An error in any of them makes the load run again in order, so the error reported
  // is always the first, as with one thread.
  constexpr std::int64_t kSegment = 1 << 14;
  const std::int64_t segs = (valid.w + kSegment - 1) / kSegment, items = valid.h * segs;
  auto load_item = [&](std::int64_t it, bool& nonfinite) {
    const std::int64_t y = valid.y + it / segs, x0 = (it % segs) * kSegment;
    const std::int64_t len = std::min(kSegment, valid.w - x0);
    const std::int64_t row = row_of_.empty() ? y : row_of_[static_cast<std::size_t>(y)];
    const std::int64_t src = (full ? y * width_ + valid.x : (y - valid.y) * valid.w) + x0;
    const LoadStats st =
        load_active(wire_, codec_, opts_.opaque, input, src, planes_, row * width_ + valid.x + x0,
                    len, valid_, check, opts_.far_depth);
    nonfinite = nonfinite || st.nonfinite;
    return st.active;
  };
  auto serial = [&](bool& nonfinite) {
    std::int64_t active = 0;
    for (std::int64_t it = 0; it < items; ++it) active += load_item(it, nonfinite);
    return active;
  };
  std::int64_t active = 0;
  bool nonfinite = false;
  try {
    if (threads_ > 1 && valid.w * valid.h >= kParallelPixels && items > 1) {
      bool failed = false;
#pragma omp parallel for num_threads(threads_) schedule(static) reduction(+ : active) \
    reduction(|| : nonfinite, failed)
      for (std::int64_t it = 0; it < items; ++it) {
        try {
          active += load_item(it, nonfinite);
        } catch (...) {
          failed = true;
        }
      }
      if (failed) {
        valid_.reset(width_ * height_);
        nonfinite = false;
        active = serial(nonfinite);
      }
    } else {
      active = serial(nonfinite);
    }
  } catch (const Error&) {
    if (check && wire_.has_color) require_finite(input, wire_.color, valid);
    throw;
  }
  if (nonfinite) require_finite(input, wire_.color, valid);
  return active;
}

// --- piece exchange ---------------------------------------------------------------------------

void Compositor::send_piece(int peer, int tag, const PieceHeader& h, Range x, const WireFormat& w) {
  const bool sparse = opts_.encoding == Encoding::sparse;
  if (sparse) transport_->post_send(peer, tag + kHeader, cbytes_of(&h, sizeof h));
  pixels_sent_ += h.carried();
  if (sparse && h.carried() == 0) return;  // the header says it all
  if (h.runs) transport_->post_send(peer, tag + kRuns, cbytes_of(runs_ + x.begin, h.run_bytes()));
  const PieceView v = piece_at(w, h, planes_, x, runs_ + x.begin);
  if (w.has_color) transport_->post_send(peer, tag + kColor, cbytes_of(v.color, h.color_bytes(w)));
  if (w.has_depth) transport_->post_send(peer, tag + kDepth, cbytes_of(v.depth, h.depth_bytes(w)));
}

void Compositor::post_payload(int peer, int tag, const PieceHeader& h, const WireFormat& w,
                              std::byte* runs, std::byte* color, std::byte* depth, Incoming& in) {
  in.count = 0;
  if (opts_.encoding == Encoding::sparse && h.carried() == 0) return;
  if (h.runs)
    in.parts[in.count++] = transport_->post_recv(peer, tag + kRuns, bytes_of(runs, h.run_bytes()));
  if (w.has_color)
    in.parts[in.count++] =
        transport_->post_recv(peer, tag + kColor, bytes_of(color, h.color_bytes(w)));
  if (w.has_depth)
    in.parts[in.count++] =
        transport_->post_recv(peer, tag + kDepth, bytes_of(depth, h.depth_bytes(w)));
}

void Compositor::wait_payload(Incoming& in) {
  for (int i = 0; i < in.count; ++i) transport_->wait(in.parts[i]);
  in.count = 0;
}

void Compositor::check_header(const PieceHeader& h, Range x, const WireFormat& w, int peer) const {
  const auto n = static_cast<std::uint64_t>(x.size());
  if (h.pixels != n || h.active > n || h.runs > n || h.dense > 1 ||
      (!h.dense && h.run_bytes() + h.active * w.pixel_bytes() > n * w.pixel_bytes()))
    throw Error("rank " + std::to_string(rank_) + ": corrupt piece header from rank " +
                std::to_string(peer) + " (pixels " + std::to_string(h.pixels) + ", expected " +
                std::to_string(n) + ", active " + std::to_string(h.active) + ", runs " +
                std::to_string(h.runs) + ")");
}

// Range x of a memory peer's exposed memory, encoded with header slot `slot` (in place, see
// encode_piece), once the peer has reached `stage`.
PieceView Compositor::peer_piece(int peer, int slot, Range x, const WireFormat& w,
                                 std::uint64_t stage) {
  transport_->await(peer, stage);
  const bool sparse = opts_.encoding == Encoding::sparse;
  const PieceHeader h = sparse ? peer_headers(peer)[slot] : PieceHeader::dense_of(x.size());
  if (sparse) check_header(h, x, w, peer);
  transport_->count_bytes((sparse ? sizeof h : 0) + h.payload_bytes(w));
  pixels_sent_ += h.carried();
  return piece_at(w, h, peer_planes(peer), x, peer_runs(peer) + x.begin, true);
}

// --- threads --------------------------------------------------------------------------------

// Calls f(part) for parts of range r: one per thread, in parallel, when r is large, else r
// whole. Part borders fall on multiples of 64 pixels, so threads rarely share a word of the valid
// mask. The first exception of a part is rethrown once all parts are done.
template <class F>
void Compositor::for_ranges(Range r, F&& f) {
  if (threads_ <= 1 || r.size() < kParallelPixels) return f(r);
  const std::int64_t step = (r.size() / threads_ + 63) / 64 * 64;
  const int parts = static_cast<int>((r.size() + step - 1) / step);
  std::exception_ptr error;
#pragma omp parallel for num_threads(threads_) schedule(static)
  for (int i = 0; i < parts; ++i) {
    try {
      f(Range{r.begin + i * step, std::min(r.end, r.begin + (i + 1) * step)});
    } catch (...) {
#pragma omp critical(numacomp_part_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

// Calls f(part, range) for parts of piece v over r: a dense piece split as for_ranges splits r
// (its pixels are contiguous on the wire, and every pixel is blended or decoded on its own, so the
// bytes do not depend on the split), a sparse one whole.
template <class F>
void Compositor::for_parts(const WireFormat& w, const PieceView& v, Range r, F&& f) {
  if (!v.h.dense) return f(v, r);
  const std::size_t cb = w.color_bytes(), db = w.depth_bytes();
  for_ranges(r, [&](Range x) {
    const std::size_t off = static_cast<std::size_t>(x.begin - r.begin);
    PieceView part = v;
    part.h = PieceHeader::dense_of(x.size());
    if (v.color) part.color = v.color + off * cb;
    if (v.depth) part.depth = v.depth + off * db;
    f(part, x);
  });
}

std::int64_t Compositor::blend(const PieceView& v, Range r, bool incoming_front) {
  std::int64_t blended = 0;
  for_parts(wire_, v, r, [&](const PieceView& part, Range x) {
    const std::int64_t n = blend_piece(wire_, part, planes_, valid_, x, incoming_front);
#pragma omp atomic
    blended += n;
  });
  return blended;
}

void Compositor::decode(const WireFormat& g, const PieceView& v, Range r, const ImageView& out,
                        bool with_depth) {
  for_parts(g, v, r, [&](const PieceView& part, Range x) {
    decode_piece(g, codec_, part, x, out, rows_, with_depth);
  });
}

// --- fold and rounds ---------------------------------------------------------------------------

void Compositor::run_fold() {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  const std::int64_t n = plan_.pixels;
  if (n == 0 || me.fold == RankPlan::Fold::none) return;
  const bool mapped = transport_->maps_memory(me.fold_peer);
  const Range all{0, n};
  if (me.fold == RankPlan::Fold::send) {
    header_slot(0) = encode_piece(wire_, planes_, valid_, all, runs_, opts_.encoding, mapped);
    if (mapped) {
      transport_->publish(stage_fold());  // the receiver reads our image in place
      return;
    }
    send_piece(me.fold_peer, kFoldTag, header_slot(0), all, wire_);
    transport_->wait_all();
    return;
  }
  PieceView v;
  if (mapped) {
    v = peer_piece(me.fold_peer, 0, all, wire_, stage_fold());
  } else {
    PieceHeader& h = in_headers_[0];
    if (opts_.encoding == Encoding::sparse) {
      transport_->wait(
          transport_->post_recv(me.fold_peer, kFoldTag + kHeader, bytes_of(&h, sizeof h)));
      check_header(h, all, wire_, me.fold_peer);
    } else {
      h = PieceHeader::dense_of(n);
    }
    std::byte* buf = inbox_[0].data();
    const BufferLayout l = BufferLayout::of(h, wire_);
    Incoming& in = incoming(0);
    post_payload(me.fold_peer, kFoldTag, h, wire_, buf + l.runs, buf + l.color, buf + l.depth, in);
    wait_payload(in);
    v = PieceView{h, reinterpret_cast<const RunWord*>(buf + l.runs), buf + l.color, buf + l.depth};
  }
  // The receiver is in front of its fold partner.
  blended_ += static_cast<std::uint64_t>(blend(v, all, false));
  transport_->wait_all();
}

void Compositor::run_round(int r) {
  const Round& rd = plan_.rank[static_cast<std::size_t>(rank_)].rounds[static_cast<std::size_t>(r)];
  const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
  const int k = static_cast<int>(rd.group.size());
  const bool sparse = opts_.encoding == Encoding::sparse;
  const int tag = round_tag(r);
  auto slot = [&](int m) { return static_cast<std::size_t>(m < rd.position ? m : m - 1); };
  auto peer = [&](int m) { return rd.group[static_cast<std::size_t>(m)]; };
  auto piece = [&](int m) { return rd.pieces[static_cast<std::size_t>(m)]; };
  auto messages = [&](int m) { return m != rd.position && !transport_->maps_memory(peer(m)); };

  // Encode the pieces the other members keep, in place, and tell memory peers they are ready.
  for (int m = 0; m < k; ++m)
    if (m != rd.position)
      header_slot(round_slot(r, m)) =
          encode_piece(wire_, planes_, valid_, piece(m), runs_ + piece(m).begin, opts_.encoding,
                       transport_->maps_memory(peer(m)));
  if (mapped_) transport_->publish(stage_round(r));

  // Message peers: post every receive (of headers when sparse), then every send, so all transfers
  // are in flight together.
  auto post_payload_of = [&](int m) {
    std::byte* buf = inbox_[slot(m)].data();
    const PieceHeader& h = in_headers_[static_cast<std::size_t>(m)];
    const BufferLayout l = BufferLayout::of(h, wire_);
    post_payload(peer(m), tag, h, wire_, buf + l.runs, buf + l.color, buf + l.depth, incoming(m));
  };
  for (int m = 0; m < k; ++m) {
    if (!messages(m)) continue;
    if (!mine.empty()) {
      PieceHeader& h = in_headers_[static_cast<std::size_t>(m)];
      if (sparse) {
        incoming(m).header = transport_->post_recv(peer(m), tag + kHeader, bytes_of(&h, sizeof h));
      } else {
        h = PieceHeader::dense_of(mine.size());
        post_payload_of(m);
      }
    }
    if (!piece(m).empty()) send_piece(peer(m), tag, header_slot(round_slot(r, m)), piece(m), wire_);
  }
  if (sparse && !mine.empty())
    for (int m = 0; m < k; ++m) {
      if (!messages(m)) continue;
      transport_->wait(incoming(m).header);
      check_header(in_headers_[static_cast<std::size_t>(m)], mine, wire_, peer(m));
      post_payload_of(m);
    }

  // Blend in a fixed order, independent of arrival, so results are reproducible: the members in
  // front of this rank from nearest to farthest (each goes in front of the accumulator), then the
  // members behind it from nearest to farthest (each goes behind). The accumulator is this rank's
  // own piece of its working image.
  auto take = [&](int m) {
    PieceView v;
    if (!messages(m)) {
      v = peer_piece(peer(m), round_slot(r, rd.position), mine, wire_, stage_round(r));
    } else {
      wait_payload(incoming(m));
      const std::byte* buf = inbox_[slot(m)].data();
      const PieceHeader& h = in_headers_[static_cast<std::size_t>(m)];
      const BufferLayout l = BufferLayout::of(h, wire_);
      v = PieceView{h, reinterpret_cast<const RunWord*>(buf + l.runs), buf + l.color,
                    buf + l.depth};
    }
    blended_ += static_cast<std::uint64_t>(blend(v, mine, m < rd.position));
  };
  if (!mine.empty()) {
    for (int m = rd.position - 1; m >= 0; --m) take(m);
    for (int m = rd.position + 1; m < k; ++m) take(m);
  }
  transport_->wait_all();
}

// --- the result ---------------------------------------------------------------------------------

// The wire format of results: the rounds' format, without depth when the output takes none (then
// alpha travels even for opaque scenes, since it can no longer be rebuilt from depth).
WireFormat Compositor::result_wire(bool with_depth) const {
  WireFormat g = wire_;
  if (!with_depth && g.mode != Mode::depth) {
    g.has_depth = false;
    g.alpha = true;
  }
  return g;
}

void Compositor::gather(const ImageView& output) {
  // Whether the root wants depth back, and in which colour format, is known only to the root.
  int root_info[2] = {0, 0};
  if (rank_ == opts_.root) {
    root_info[0] = output.desc().depth && opts_.mode != Mode::over;
    root_info[1] = static_cast<int>(output.desc().color);
  }
  MPI_Bcast(root_info, 2, MPI_INT, opts_.root, comm_);
  const bool with_depth = root_info[0] != 0;
  const ColorFormat out_fmt = static_cast<ColorFormat>(root_info[1]);
  const WireFormat g = result_wire(with_depth);
  if (opts_.encoding == Encoding::dense && g.identity() && rows_.empty() &&
      opts_.mode != Mode::depth)
    return gather_dense(output, with_depth, out_fmt);

  const bool sparse = opts_.encoding == Encoding::sparse;
  const int gs = gather_slot();
  if (rank_ != opts_.root) {
    const Range x = owned();
    if (x.empty()) return;
    // A root that reads our memory writes every output pixel anyway, so runs would save it no
    // copy, only cost us the scan: memory roots get the dense piece.
    const bool mapped = transport_->maps_memory(opts_.root);
    header_slot(gs) = encode_piece(g, planes_, valid_, x, runs_ + x.begin,
                                   mapped ? Encoding::dense : opts_.encoding, mapped);
    if (mapped) {
      transport_->publish(stage_gather());  // the root reads it in place
      return;
    }
    send_piece(opts_.root, kGatherTag, header_slot(gs), x, g);
    transport_->wait_all();
    return;
  }

  // Root. Message peers' results land in the root's own working planes at their range (which
  // the root no longer needs, and which no memory peer reads any more: see the top of the file);
  // memory peers' are read in place. Every piece is then decoded into the output.
  auto result_of = [&](int r) { return plan_.rank[static_cast<std::size_t>(r)].result; };
  auto message_peer = [&](int r) {
    return r != rank_ && !result_of(r).empty() && !transport_->maps_memory(r);
  };
  // A dense piece whose bytes the output stores as they are (working format, float depth, rows in
  // order) lands straight in the output, as in gather_dense, and is not decoded; other pieces land
  // in the working planes and are decoded into the output below.
  const bool output_as_wire = g.identity() && !codec_.quantised() && rows_.empty() &&
                              opts_.mode != Mode::depth && out_fmt == opts_.precision;
  auto post_payload_of = [&](int r) {
    const Range x = result_of(r);
    const PieceHeader& h = in_headers_[static_cast<std::size_t>(r)];
    if (output_as_wire && h.dense) {
      const auto at = static_cast<std::size_t>(x.begin);
      post_payload(r, kGatherTag, h, g, nullptr, output.color() + at * bytes_per_pixel(out_fmt),
                   with_depth ? reinterpret_cast<std::byte*>(output.depth() + at) : nullptr,
                   incoming(r));
      return;
    }
    const PieceView v = piece_at(g, h, planes_, x, runs_ + x.begin);
    post_payload(r, kGatherTag, h, g, reinterpret_cast<std::byte*>(runs_ + x.begin),
                 const_cast<std::byte*>(v.color), const_cast<std::byte*>(v.depth), incoming(r));
  };
  for (int r : plan_.virtual_ranks) {
    if (!message_peer(r)) continue;
    PieceHeader& h = in_headers_[static_cast<std::size_t>(r)];
    if (sparse) {
      incoming(r).header = transport_->post_recv(r, kGatherTag + kHeader, bytes_of(&h, sizeof h));
    } else {
      h = PieceHeader::dense_of(result_of(r).size());
      post_payload_of(r);
    }
  }
  const Range own = owned();
  if (!own.empty()) {
    const PieceHeader h = encode_piece(g, planes_, valid_, own, runs_, Encoding::dense);
    decode(g, piece_at(g, h, planes_, own, nullptr), own, output, with_depth);
  }
  for (int r : plan_.virtual_ranks) {
    const Range x = result_of(r);
    if (r == rank_ || x.empty() || !transport_->maps_memory(r)) continue;
    decode(g, peer_piece(r, gs, x, g, stage_gather()), x, output, with_depth);
  }
  if (sparse)
    for (int r : plan_.virtual_ranks) {
      if (!message_peer(r)) continue;
      transport_->wait(incoming(r).header);
      check_header(in_headers_[static_cast<std::size_t>(r)], result_of(r), g, r);
      post_payload_of(r);
    }
  transport_->wait_all();
  for (int r : plan_.virtual_ranks) {
    if (!message_peer(r) || (output_as_wire && in_headers_[static_cast<std::size_t>(r)].dense))
      continue;  // received straight into the output
    const Range x = result_of(r);
    decode(g, piece_at(g, in_headers_[static_cast<std::size_t>(r)], planes_, x, runs_ + x.begin), x,
           output, with_depth);
  }
  if (output.desc().depth && !with_depth)
    std::fill_n(output.depth(), output.desc().pixels(), kEmptyDepth);
}

// The gather of the default options: dense pieces in the working format, received straight into
// the output when the formats match.
void Compositor::gather_dense(const ImageView& output, bool with_depth, ColorFormat out_fmt) {
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  const bool direct = out_fmt == opts_.precision;
  if (rank_ != opts_.root) {
    const Range x = owned();
    if (x.empty()) return;
    valid_.make_valid(wire_, planes_, x);
    if (transport_->maps_memory(opts_.root)) {
      transport_->publish(stage_gather());  // a mapped root reads in place
      return;
    }
    const std::size_t len = static_cast<std::size_t>(x.size());
    transport_->post_send(
        opts_.root, kGatherTag + kColor,
        bytes_of(work_.color() + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
    if (with_depth)
      transport_->post_send(opts_.root, kGatherTag + kDepth,
                            bytes_of(work_.depth() + x.begin, len * sizeof(float)));
    pixels_sent_ += len;
    transport_->wait_all();
    return;
  }

  // Root. Message peers: receive straight into the output when formats match, else into the
  // (full-size) working image and convert once they arrived. Memory peers: convert straight out
  // of their working image into the output.
  std::byte* dst_c = direct ? output.color() : work_.color();
  for (int r : plan_.virtual_ranks) {
    const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
    if (r == rank_ || x.empty() || transport_->maps_memory(r)) continue;
    const std::size_t len = static_cast<std::size_t>(x.size());
    transport_->post_recv(r, kGatherTag + kColor,
                          bytes_of(dst_c + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
    if (with_depth)
      transport_->post_recv(r, kGatherTag + kDepth,
                            bytes_of(output.depth() + x.begin, len * sizeof(float)));
  }
  // Converts (or copies) range x of an image laid out like the output into it.
  auto place = [&](const std::byte* color, const float* depth, Range x) {
    for_ranges(x, [&](Range p) {
      convert_color(opts_.precision, color, out_fmt, output.color(), width_, height_, p.begin,
                    p.end);
      if (with_depth) std::copy(depth + p.begin, depth + p.end, output.depth() + p.begin);
    });
  };
  const Range own = owned();
  if (!own.empty()) {
    valid_.make_valid(wire_, planes_, own);
    place(work_.color(), work_.depth(), own);
  }
  for (int r : plan_.virtual_ranks) {
    const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
    if (r == rank_ || x.empty() || !transport_->maps_memory(r)) continue;
    transport_->await(r, stage_gather());
    const Planes pp = peer_planes(r);
    place(pp.color, with_depth ? pp.depth : nullptr, x);
    transport_->count_bytes(static_cast<std::uint64_t>(x.size()) *
                            (bpp + (with_depth ? sizeof(float) : 0)));
    pixels_sent_ += static_cast<std::uint64_t>(x.size());
  }
  transport_->wait_all();
  if (!direct)
    for (int r : plan_.virtual_ranks) {
      const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
      if (r != rank_ && !x.empty() && !transport_->maps_memory(r))
        for_ranges(x, [&](Range p) {
          convert_color(opts_.precision, work_.color(), out_fmt, output.color(), width_, height_,
                        p.begin, p.end);
        });
    }
  if (output.desc().depth && !with_depth)
    std::fill_n(output.depth(), output.desc().pixels(), kEmptyDepth);
}

void Compositor::write_owned(const ImageView& output) {
  const Range x = owned();
  if (x.empty()) return;
  const bool with_depth = output.desc().depth && opts_.mode != Mode::over;
  const WireFormat g = result_wire(with_depth);
  // Through the wire format, as a gathered result would be, so both agree bit for bit.
  const PieceHeader h = encode_piece(g, planes_, valid_, x, runs_, Encoding::dense);
  decode(g, piece_at(g, h, planes_, x, nullptr), x, output, with_depth);
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output) {
  return composite(input, output, Rect::full(width_, height_));
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output,
                                 const Rect& valid) {
  ++frame_;
  pixels_sent_ = blended_ = 0;
  FrameStats st;
  const std::uint64_t sent0 = transport_->bytes_sent();
  const double t0 = now_ms();
  // Loading checks the data itself (finite colour, and the promises of opaque and quantised
  // depth); those errors, like the arguments', must reach every rank before any of them waits on
  // a peer, so validation and loading share one agreement.
  std::int64_t active = 0;
  agree(comm_, [&] {
    validate_frame(input, output, valid);
    const ConstImageView in =
        opts_.sanitize != Sanitize::off && wire_.has_color
            ? sanitized_input(input, wire_.color, opts_.sanitize, valid, sanitized_)
            : input;
    active = load_input(in, valid);
  });
  run_fold();
  if (plan_.rank[static_cast<std::size_t>(rank_)].fold != RankPlan::Fold::send)
    for (int r = 0; r < plan_.rounds(); ++r) run_round(r);
  const double t1 = now_ms();
  if (opts_.gather)
    gather(output);
  else
    write_owned(output);
  if (barrier_) MPI_Barrier(comm_);
  st.composite_ms = t1 - t0;
  st.gather_ms = now_ms() - t1;
  st.bytes_sent = transport_->bytes_sent() - sent0;
  st.active_pixels = static_cast<std::uint64_t>(active);
  st.pixels_sent = pixels_sent_;
  st.blended_pixels = st.max_blended_pixels = blended_;
  return st;
}

FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local) {
  FrameStats out;
  double t[2] = {local.composite_ms, local.gather_ms};
  MPI_Allreduce(MPI_IN_PLACE, t, 2, MPI_DOUBLE, MPI_MAX, comm);
  std::uint64_t b[4] = {local.bytes_sent, local.active_pixels, local.pixels_sent,
                        local.blended_pixels};
  MPI_Allreduce(MPI_IN_PLACE, b, 4, MPI_UINT64_T, MPI_SUM, comm);
  std::uint64_t mx = local.max_blended_pixels;
  MPI_Allreduce(MPI_IN_PLACE, &mx, 1, MPI_UINT64_T, MPI_MAX, comm);
  out.composite_ms = t[0];
  out.gather_ms = t[1];
  out.bytes_sent = b[0];
  out.active_pixels = b[1];
  out.pixels_sent = b[2];
  out.blended_pixels = b[3];
  out.max_blended_pixels = mx;
  return out;
}

}  // namespace numacomp
