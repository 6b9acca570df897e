#include "collectives/compositor.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>

#include "collectives/backend.hpp"
#include "collectives/schedule.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"
#include "runtime/hosts.hpp"
#include "runtime/names.hpp"
#include "runtime/topology.hpp"
#include "runtime/watchdog.hpp"
#include "transport/progress.hpp"
#ifdef NUMACOMP_HAVE_CUDA
#include "collectives/cuda/device.hpp"
#include "transport/cuda_ipc.hpp"
#endif

namespace numacomp {

// Execution of a plan, once for host and device images: the pixel work goes through a backend
// (collectives/backend.hpp: host memory and SIMD kernels, or device memory and CUDA kernels), and
// the device backend stages the bytes of message pieces through pinned host memory (MPI never
// sees a device pointer). Each rank's working image lives in memory its transport exposes. A group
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
// encoded (and its header slots written); stage_read: the member's last round is blended, so it
// reads no peer's pieces any more; stage_gather: its result is encoded for the root (or,
// when the root's output is its lent result, written into it by this rank, in the gather or
// already by its last blend: the root reads its lent result only after every such stage, and
// every rank writes there only after the frame's first agreement, so never while the root's
// caller may still read the previous frame's result). A
// reader of round r awaits the member's stage_round(r). The ranges are safe without further
// locking: in round r a rank writes (encodes) only the pieces it gives away and, while blending,
// only its kept piece; peers read only their own kept pieces from it, which are disjoint from
// each other and from ours; round r+1 writes inside the round-r kept piece, which no peer read in
// round r. (What a peer reads of a piece, compacted or in place, lies inside the piece's range and
// its runs; each piece has one reader, so whether it is compacted is decided per piece.) That
// holds in bytes where every stage lays pixel i out at the same slot; a result wire with wider
// colour slots than the rounds' (an opaque scene's gather without depth restores alpha) puts a
// rank's result over bytes that held other pieces of it, so the gather then first awaits the
// stage_read of every memory peer that read this rank's pieces (Compositor::await_readers). The
// root receives a message peer's result into its own planes only once that result exists, which
// needs every rank that took part of its range from the root to have finished that round's reading.
// An error agreement of every rank (a barrier), when any rank maps a peer or the pixels live on a
// device, ends each frame, so no rank's next load overwrites memory a peer (or the gathering root)
// is still reading, and an error on one rank (a corrupt header, a CUDA error) reaches all of them
// there: a failing rank first releases the peers waiting for it (Transport::fail).
//
// One pass (CompositeOptions::one_pass, ranks that share one GPU): no fold and no rounds. Every
// rank stages its input in the frame's first agreement (a copy into its exposed memory, or none
// for a lent framebuffer) and the other ranks publish stage_gather; the root awaits each of them,
// runs plan_program(plan_) over every rank's pixels in one kernel and writes its output. The
// closing agreement keeps every rank's staged pixels unchanged until the root's pass is done.

namespace {

// Tags on the compositor's private communicator: four per exchange (header, runs, colour, depth):
// the fold 0..3, the gather 4..7, round r 8 + 4r ... (all far below the MPI minimum of 32767).
constexpr int kFoldTag = 0;
constexpr int kGatherTag = 4;
int round_tag(int r) {
  return 8 + 4 * r;
}
enum Part { kHeader = 0, kRuns = 1, kColor = 2, kDepth = 3 };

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
  add(to_string(o.device));
  add(to_string(o.encoding));
  add("wire");
  add(o.wire_color ? to_string(*o.wire_color) : "=");
  add(to_string(o.wire_depth));
  add("range");
  add(std::to_string(std::bit_cast<std::uint64_t>(o.depth_near)));
  add(std::to_string(std::bit_cast<std::uint64_t>(o.depth_far)));
  add(o.opaque ? "opaque" : "-");
  add(o.interleave ? "interleave" : "-");
  add(o.lend_result ? "lend-result" : "-");
  add(o.locality ? "locality" : "-");
  add(o.one_pass ? "one-pass" : "-");
  add(o.topology_file);
  add("sanitize");
  add(to_string(o.sanitize));
  add("far");
  add(std::to_string(std::bit_cast<std::uint32_t>(o.far_depth)));
  add("order");
  for (int r : o.order) add(std::to_string(r));
  add("parts");
  for (const CompositeOptions::Part& part : o.parts) {
    add(std::to_string(part.rows));
    add(std::to_string(part.root));
  }
  // The row order by a digest (FNV-1a): it has a value per image row.
  std::uint64_t digest = 1469598103934665603ull;
  for (std::int64_t v : o.row_order)
    digest = (digest ^ static_cast<std::uint64_t>(v)) * 1099511628211ull;
  add("rows");
  add(std::to_string(o.row_order.size()));
  add(std::to_string(digest));
  return s;
}

void check_options(const CompositeOptions& o) {
  if (std::isnan(o.far_depth))
    throw Error("far depth is NaN; background lies at or beyond a depth, +infinity by default");
  if (o.wire_color && bytes_per_pixel(*o.wire_color) > bytes_per_pixel(o.precision))
    throw Error("wire colour format " + std::string(to_string(*o.wire_color)) +
                " is wider than the compositing precision " + std::string(to_string(o.precision)) +
                "; it would only add bytes");
  if (o.lend_result && !o.gather)
    throw Error("lend_result lends the root's output of a gather; without gather there is none");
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

// Why the device backend cannot composite with these options ("" when it can). Sanitising is
// not among them: it is refused later, with its own message, since callers sanitise before the
// upload.
[[maybe_unused]] std::string gpu_refusal(const CompositeOptions& o) {
  if (o.mode != Mode::z && o.mode != Mode::over && o.mode != Mode::depth)
    return std::string(to_string(o.mode)) + " mode";
  if (o.wire_color && *o.wire_color != o.precision) return "a wire colour narrower than precision";
  if (o.wire_depth != DepthWire::f32) return "quantised wire depth";
  if (o.opaque) return "opaque colour";
  if (o.interleave) return "interleaved rows";
  if (o.far_depth != kEmptyDepth) return "a far depth other than +infinity";
  if (o.lend_result) return "a lent result buffer";
  if (!o.parts.empty()) return "several result parts";
  if (!o.row_order.empty()) return "a row order";
  return "";
}

// The result parts and the row order against the image's height and the communicator's size.
void check_parts(const CompositeOptions& o, std::int64_t height, int size) {
  if (!o.row_order.empty()) {
    if (o.interleave)
      throw Error("a row order and interleave both order the working rows: choose one");
    if (static_cast<std::int64_t>(o.row_order.size()) != height)
      throw Error("the row order has " + std::to_string(o.row_order.size()) +
                  " rows, but the image has " + std::to_string(height));
    std::vector<char> seen(static_cast<std::size_t>(height), 0);
    for (std::int64_t v : o.row_order) {
      if (v < 0 || v >= height || seen[static_cast<std::size_t>(v)])
        throw Error("the row order is not a permutation of the image's " + std::to_string(height) +
                    " rows (row " + std::to_string(v) + ")");
      seen[static_cast<std::size_t>(v)] = 1;
    }
  }
  if (o.parts.empty()) return;
  if (!o.gather) throw Error("result parts are gathered onto their roots: they need gather");
  if (o.interleave)
    throw Error("result parts are bands of working rows, which interleave deals round-robin");
  std::int64_t rows = 0;
  std::vector<char> root(static_cast<std::size_t>(size), 0);
  for (std::size_t i = 0; i < o.parts.size(); ++i) {
    const CompositeOptions::Part& p = o.parts[i];
    if (p.rows < 0)
      throw Error("result part " + std::to_string(i) + " has " + std::to_string(p.rows) + " rows");
    if (p.root < 0 || p.root >= size)
      throw Error("result part " + std::to_string(i) + "'s root " + std::to_string(p.root) +
                  " is not a rank of this communicator (0.." + std::to_string(size - 1) + ")");
    if (root[static_cast<std::size_t>(p.root)])
      throw Error("rank " + std::to_string(p.root) + " is the root of two result parts");
    root[static_cast<std::size_t>(p.root)] = 1;
    rows += p.rows;
  }
  if (rows != height)
    throw Error("the result parts have " + std::to_string(rows) +
                " rows in all, but the image has " + std::to_string(height));
}

}  // namespace

NUMACOMP_ENUM_NAMES(Device, parse_device, "device", "cpu", "gpu", "auto")

Device resolve_device(MPI_Comm comm, const CompositeOptions& o, std::string* note) {
  if (note) note->clear();
  if (o.device == Device::cpu) return Device::cpu;
  std::string why;
#ifdef NUMACOMP_HAVE_CUDA
  const bool mine = cuda_usable();
  int all = mine ? 1 : 0;
  MPI_Allreduce(MPI_IN_PLACE, &all, 1, MPI_INT, MPI_MIN, comm);
  if (all) {
    why = gpu_refusal(o);
    if (why.empty()) return Device::gpu;
    if (o.device == Device::gpu)
      throw CollectiveError("device gpu cannot composite with " + why +
                            " (the GPU composites z, over or depth mode, dense at the working "
                            "precision; use device auto or cpu)");
    return Device::cpu;
  }
  why = mine ? "another rank has no usable GPU" : cuda_unusable_reason();
#else
  why = "numacomp was built without CUDA";
#endif
  if (note && o.device == Device::gpu) *note = "gpu unavailable: " + why;
  return Device::cpu;
}

Compositor::Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height,
                       const CompositeOptions& opts, const Config& env)
    : width_(width), height_(height), opts_(opts) {
  if (opts_.transport.empty()) opts_.transport = env.transport;
  std::byte* mem = nullptr;  // this rank's exposed memory
  MPI_Comm_dup(comm, &comm_);
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  HostShape shape;
  try {
    opts_.device = resolve_device(comm_, opts_, &device_note_);
    const bool gpu = opts_.device == Device::gpu;
    // A CPU fallback of a GPU request takes the host's transports.
    if (!gpu && opts_.transport == "cuda" && opts.device != Device::cpu) opts_.transport = "auto";
    // Asked of every rank whatever its options, which are compared only below.
    shape = host_shape(comm_, env.virtual_hosts);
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
      const std::string& t = opts_.transport;
      if (gpu ? t != "auto" && t != "cuda" && t != "mpi" && t != "shm"
              : t != "auto" && t != "mpi" && t != "shm")
        throw Error("unknown transport '" + t + "' (expected auto, mpi or shm" +
                    (gpu ? ", or cuda)" : ")"));
      if (gpu && opts_.sanitize != Sanitize::off)
        throw Error(
            "sanitize is not done on the GPU: sanitise the input before uploading it "
            "(sanitized_input, runtime/sanitize.hpp); the GPU checks that it is finite");
      check_options(opts_);
      check_parts(opts_, height, size_);
      // Small frames among ranks that take turns on the cores: every image onto the root.
      const auto bpp = static_cast<int>(
          WireFormat::of(opts.mode, opts.precision, opts.precision, true, DepthWire::f32)
              .pixel_bytes());  // the working format's
      if (opts.strategy.kind == Strategy::Kind::automatic && !gpu && opts.gather &&
          shape.one_host && shape.crowded && root_plan_pays(size_, width * height, bpp))
        plan_ = make_root_plan(size_, order, width * height, opts.root);
      else
        plan_ = k_topology.empty()
                    ? plan_for(opts.strategy, size_, order, width * height, opts.root)
                    : make_plan(size_, k_topology, order, width * height);
    });
    // Every rank passed its own checks; now make sure they all asked for the same thing.
    agree_on_value(comm_,
                   "the compositing setup (image size, mode, precision, strategy, root, gather, "
                   "transport, device, encoding, wire formats, opaque, interleave, order)",
                   fingerprint(width, height, opts_));
    opts_.order = plan_.order;
#ifdef NUMACOMP_HAVE_CUDA
    if (gpu) {
      const bool ipc = opts_.transport == "auto" || opts_.transport == "cuda";
      auto tx = std::make_unique<CudaIpcTransport>(comm_, env.virtual_hosts, env.timeout_s, ipc);
      CudaIpcTransport* cuda = tx.get();
      transport_ = std::move(tx);
      wire_ = WireFormat::of(opts_.mode, opts_.precision, opts_.precision, true, DepthWire::f32);
      backend_ = make_device_backend(opts_, wire_, width, height);
      // With the sparse encoding, the framebuffer's tile flags follow its planes (TileMask).
      const std::size_t tile_flags =
          opts_.encoding == Encoding::sparse
              ? static_cast<std::size_t>(TileMask::count_for(width, height))
              : 0;
      layout_ = std::make_unique<ExposedLayout>(
          ExposedLayout::of(ImageDesc{width, height, opts_.precision, opts_.mode != Mode::over},
                            wire_, false, 0, 256, tile_flags));
      mem = transport_->expose(std::max<std::size_t>(layout_->bytes, 256));
      backend_->attach(mem, *layout_);
      agree(comm_, [&] {
        if (opts_.transport == "cuda")
          for (int p = 0; p < size_; ++p)
            if (p != rank_ && cuda->same_host(p) && !cuda->maps_memory(p))
              throw Error("transport cuda: rank " + std::to_string(rank_) +
                          " cannot map the memory of rank " + std::to_string(p) + ": " +
                          cuda->path(p));
      });
      // One pass: every rank maps every other on this rank's device (a symmetric relation, so
      // every rank finds the same; the reduction makes sure of it).
      int one = opts_.one_pass && opts_.gather && opts_.parts.empty() && size_ > 1 &&
                size_ <= backend_->one_pass_ranks() && width * height > 0;
      for (int p = 0; p < size_ && one; ++p)
        if (p != rank_ && !cuda->same_device(p)) one = 0;
      MPI_Allreduce(MPI_IN_PLACE, &one, 1, MPI_INT, MPI_MIN, comm_);
      if (one) {
        one_pass_ = true;
        program_ = plan_program(plan_);
        pass_sources_.resize(static_cast<std::size_t>(size_));
      }
      if (env.log_transport) {
        const std::string text = cuda->describe_all();
        if (rank_ == 0) std::fprintf(stderr, "numacomp: device transport:\n%s", text.c_str());
      }
    }
#endif
    if (!gpu)
      transport_ = make_transport(comm_, opts_.transport, env.virtual_hosts, env.timeout_s,
                                  env.log_transport);
  } catch (...) {
    backend_.reset();
    transport_.reset();
    MPI_Comm_free(&comm_);
    throw;
  }
  const bool gpu = opts_.device == Device::gpu;
  // Pieces travel dense on the GPU, whose sparse encoding is tile activity (the one pass's).
  pieces_ = gpu ? Encoding::dense : opts_.encoding;
  const int requested = opts_.threads > 0 ? opts_.threads : env.threads;
  threads_ = gpu ? 1 : requested > 0 ? requested : shape.threads;
  mapped_ = transport_->maps_any_memory();
  // The end-of-frame agreement is collective: every rank takes part when any rank maps a peer
  // (with several hosts some ranks map nobody, yet their partners on other hosts still wait in
  // it), and always on the device, whose errors are asynchronous.
  // The same reduction also tells whether every rank maps every other (one shared-memory host).
  int any[2] = {mapped_ || gpu ? 1 : 0, transport_->maps_all_memory() ? 0 : 1};
  MPI_Allreduce(MPI_IN_PLACE, any, 2, MPI_INT, MPI_MAX, comm_);
  agreement_ = any[0] != 0;
  const bool all_mapped = any[1] == 0;
  // A frame's agreements then reduce through shared memory: the first carries root_info_.
  if (all_mapped)
    host_max_ = HostMax::create(comm_, env.virtual_hosts,
                                1 + 4 * static_cast<std::size_t>(opts_.parts.empty() ? 1 : size_));
  // One round in which the gathering root keeps every pixel (the root plan, or a direct send of
  // fewer pixels than ranks that gives them all to it), one result, every rank mapping every
  // other: no rank but the root waits on a peer (it reads every input in place), and no rank needs
  // the root's wishes (only the root holds a result), so the frame's loads need no agreement
  // before the round; the closing one still ends every frame.
  lone_load_ = host_max_ && !gpu && opts_.gather && opts_.parts.empty() && plan_.onto_root() &&
               plan_.rank[static_cast<std::size_t>(opts_.root)].result == Range{0, plan_.pixels};

  if (!gpu) {
    wire_ = WireFormat::of(opts_.mode, opts_.precision, opts_.wire_color.value_or(opts_.precision),
                           !opts_.opaque, opts_.wire_depth);
    codec_ = DepthCodec{opts_.wire_depth, opts_.depth_near, opts_.depth_far};
    // Where every rank reads every other's pieces in place (one shared-memory host), a wire that
    // narrows only depth or leaves out alpha carries the bits the working planes already hold:
    // depth codes are whole numbers in floats, and an opaque scene's alpha is 1 on every fragment
    // and 0 elsewhere (the load checks it). Packing them would cost a pass on each side and save
    // no byte that moves, so pieces are then read as they are stored. The codec still quantises
    // and the opaque promise is still checked; a narrower colour is rounding and stays.
    if (all_mapped && (!wire_.has_color || wire_.color == wire_.work)) {
      wire_.alpha = true;
      wire_.depth = DepthWire::f32;
    }
    const int parts = static_cast<int>(plan_.virtual_ranks.size());
    if (opts_.interleave && parts > 1 && height_ > 1)
      maps_.rows = interleaved_rows(height_, parts, interleave_block(width, height_, parts));
    if (!opts_.row_order.empty()) maps_.rows = opts_.row_order;
    if (!maps_.rows.empty()) {
      maps_.row_of.resize(maps_.rows.size());
      for (std::size_t v = 0; v < maps_.rows.size(); ++v)
        maps_.row_of[static_cast<std::size_t>(maps_.rows[v])] = static_cast<std::int64_t>(v);
    }
    maps_.out_rows = maps_.rows;
  }
  // The result parts: bands of working rows, each written from its first row on.
  const int nparts = opts_.parts.empty() ? 1 : static_cast<int>(opts_.parts.size());
  if (!opts_.parts.empty()) maps_.out_rows.assign(static_cast<std::size_t>(height_), 0);
  std::int64_t row = 0;
  for (int p = 0; p < nparts; ++p) {
    const std::int64_t rows = part_rows(p);
    part_ranges_.push_back(Range{row * width, (row + rows) * width});
    if (part_root(p) == rank_) my_part_ = p;
    if (!opts_.parts.empty())
      for (std::int64_t j = 0; j < rows; ++j) maps_.out_rows[static_cast<std::size_t>(row + j)] = j;
    row += rows;
  }
  root_info_.assign(opts_.parts.empty() ? 4 : 4 * static_cast<std::size_t>(size_), 0);
  for (const RankPlan& rp : plan_.rank)
    for (const Round& rd : rp.rounds) kmax_ = std::max(kmax_, static_cast<int>(rd.group.size()));
  // The first round writes no output when another follows, or when its groups are larger than
  // pairs (only a pair's last blend writes the result in place).
  defer_check_ = !gpu && agreement_ && host_max_ && !lone_load_ &&
                 opts_.check_in_first_blend >= 0 && plan_.pixels >= opts_.check_in_first_blend &&
                 opts_.mode == Mode::over && opts_.precision == ColorFormat::rgba32f &&
                 wire_.alpha && !opts_.opaque &&
                 (plan_.rounds() >= 2 || (plan_.rounds() == 1 && kmax_ > 2));

  const ImageDesc wd{width, height, opts_.precision, opts_.mode != Mode::over};
  // Header slots: the fold's, one per round and group member, one per result part.
  const std::size_t slots = static_cast<std::size_t>(1 + plan_.rounds() * kmax_ + nparts);
  if (gpu) {
    host_headers_.resize(slots);
    headers_ = host_headers_.data();
  } else {
    // The exposed memory: colour plane, depth plane, wire planes, runs plane, header slots.
    layout_ = std::make_unique<ExposedLayout>(
        ExposedLayout::of(wd, wire_, opts_.encoding == Encoding::sparse, slots, 64));
    // The lent result follows the layout in the root's memory only (every rank knows where).
    const ExposedLayout& l = *layout_;
    const bool lends = opts_.lend_result && my_part_ >= 0;
    mem = transport_->expose(lends ? l.with_result : l.bytes);
    if (lends) {
      // Written once here, so its pages are the root's (first touch) before any frame.
      std::memset(mem + l.result_color, 0, l.with_result - l.result_color);
      result_ = result_at(mem, my_part_, true, wd.depth);
    }
    backend_ = make_host_backend(opts_, wire_, codec_, width, height, maps_, threads_);
    backend_->attach(mem, *layout_);
    runs_ = layout_->runs_of(mem);
    headers_ = layout_->headers_of(mem);
  }
  planes_ = layout_->planes(mem);
  work_ = ImageView(wd, planes_.color, planes_.depth);
  in_headers_.resize(static_cast<std::size_t>(size_));
  incoming_.resize(static_cast<std::size_t>(std::max(size_, kmax_)));
  outgoing_.resize(static_cast<std::size_t>(kmax_));

  // Receive buffers for message peers, sized once: one per other group member, each holding any
  // encoding of the largest piece this rank keeps in any round; a fold receiver needs a whole
  // image. (The gather receives into the root's own working planes, or the backend's staging.)
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  std::size_t members = me.fold == RankPlan::Fold::receive ? 1 : 0;
  std::int64_t largest = me.fold == RankPlan::Fold::receive ? plan_.pixels : 0;
  bool staged = me.fold != RankPlan::Fold::none && !maps(me.fold_peer);
  for (const Round& rd : me.rounds) {
    members = std::max(members, rd.group.size() - 1);
    largest = std::max(largest, rd.pieces[static_cast<std::size_t>(rd.position)].size());
    for (int g : rd.group)
      if (g != rank_ && !maps(g)) staged = true;
  }
  // Results that travel as messages: to a root this rank cannot map, or, on the root, from ranks
  // it cannot map.
  bool staged_results = false;
  if (opts_.gather)
    for (int p = 0; p < nparts; ++p) {
      const Range band = part_ranges_[static_cast<std::size_t>(p)];
      if (part_root(p) == rank_) {
        for (int r : plan_.virtual_ranks)
          if (r != rank_ && !maps(r) &&
              !intersect(plan_.rank[static_cast<std::size_t>(r)].result, band).empty())
            staged_results = true;
      } else if (!intersect(me.result, band).empty() && !maps(part_root(p))) {
        staged_results = true;
      }
    }
  inbox_bytes_ = encoded_bound(wire_, largest) + 128;
  backend_->reserve(staged ? members : 0, inbox_bytes_, staged || staged_results);
}

Compositor::~Compositor() {
  backend_.reset();
  transport_.reset();  // the device's: closes the peers' mappings (a barrier of the host)
  if (comm_ != MPI_COMM_NULL) MPI_Comm_free(&comm_);
}

ImageView Compositor::framebuffer() {
  if (!maps_.rows.empty())
    throw Error(
        "the framebuffer is not lent with interleave or a row order: its rows are not in image "
        "order");
  const ImageDesc d = work_.desc();
  return ImageView(d, wire_.has_color ? work_.color() : nullptr, work_.depth());
}

TileMask Compositor::framebuffer_tiles() {
  if (opts_.device != Device::gpu || !planes_.tiles)
    throw Error(
        std::string("tile flags belong to the GPU's sparse encoding; this compositor runs ") +
        (opts_.device == Device::gpu ? "the dense encoding"
                                     : "on the CPU, which finds active pixels itself"));
  return TileMask{planes_.tiles, TileMask::across(width_), TileMask::across(height_)};
}

Range Compositor::owned() const {
  return plan_.rank[static_cast<std::size_t>(rank_)].result;
}

// The working range of this rank's first blend (the whole image for a fold receiver, else its own
// piece of round 0; empty when it blends nothing before sending): the only reader of its own
// pixels there, since in that round its peers read the other pieces.
Range Compositor::first_blend() const {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  if (me.fold == RankPlan::Fold::receive) return {0, plan_.pixels};
  if (me.fold == RankPlan::Fold::send || me.rounds.empty()) return {};
  const Round& rd = me.rounds.front();
  return rd.pieces[static_cast<std::size_t>(rd.position)];
}

// What a write stage just before round r leaves unpacked: the range this rank keeps in that
// round; every other pixel it writes is sent in that round, so with a narrower wire it is written
// in the wire format at once. None without such a wire, or after the last round (the gather's
// wire is known only then).
std::optional<Range> Compositor::packed_before(int r) const {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  if (wire_.identity() || plan_.pixels == 0 || r >= static_cast<int>(me.rounds.size()))
    return std::nullopt;
  const Round& rd = me.rounds[static_cast<std::size_t>(r)];
  return rd.pieces[static_cast<std::size_t>(rd.position)];
}

// What the load leaves unpacked: a fold sender sends everything it loads (nothing kept), a fold
// receiver blends its partner's image next (nothing packed), any other rank encodes round 0.
std::optional<Range> Compositor::packed_by_load() const {
  switch (plan_.rank[static_cast<std::size_t>(rank_)].fold) {
    case RankPlan::Fold::send:
      return wire_.identity() || plan_.pixels == 0 ? std::nullopt : std::optional<Range>(Range{});
    case RankPlan::Fold::receive:
      return std::nullopt;
    case RankPlan::Fold::none:
      break;
  }
  return packed_before(0);
}

std::vector<Range> Compositor::owned_pixels() const {
  const Range x = owned();
  if (x.empty()) return {};
  if (maps_.rows.empty()) return {x};
  std::vector<Range> out;
  for (std::int64_t at = x.begin; at < x.end;) {
    const std::int64_t row = at / width_, col = at % width_;
    const std::int64_t m = std::min(x.end - at, width_ - col);
    const std::int64_t b = maps_.rows[static_cast<std::size_t>(row)] * width_ + col;
    out.push_back({b, b + m});
    at += m;
  }
  std::sort(out.begin(), out.end(), [](Range a, Range b) { return a.begin < b.begin; });
  return out;
}

Planes Compositor::peer_planes(int peer) const {
  return layout_->planes(transport_->peer_memory(peer));
}
const RunWord* Compositor::peer_runs(int peer) const {
  return layout_->runs_of(transport_->peer_memory(peer));
}
const PieceHeader* Compositor::peer_headers(int peer) const {
  return layout_->headers_of(transport_->peer_memory(peer));
}

void Compositor::validate_frame(const ConstImageView& input, const ImageView& output,
                                const Rect& valid) const {
  const ImageDesc& in = input.desc();
  if (!valid.inside(width_, height_))
    throw Error("valid region " + valid.to_string() + " is not inside the " +
                std::to_string(width_) + "x" + std::to_string(height_) + " image");
  const bool full = in.width == width_ && in.height == height_;
  const bool windowed = in.width == valid.w && in.height == valid.h;
  const bool pitched = in.width > width_ && in.height == height_;  // rows at a pitch
  if (!full && !windowed && !pitched)
    throw Error("input image is " + in.to_string() + " but the compositor was set up for " +
                std::to_string(width_) + "x" + std::to_string(height_) +
                (valid == Rect::full(width_, height_)
                     ? ""
                     : " (or the valid region's " + std::to_string(valid.w) + "x" +
                           std::to_string(valid.h) + ")") +
                " or for " + std::to_string(height_) + " rows of at least " +
                std::to_string(width_) + " pixels");
  if (pitched && opts_.sanitize != Sanitize::off)
    throw Error("an input of rows wider than the " + std::to_string(width_) + "-pixel image (" +
                in.to_string() + ") cannot be sanitised: pass it full-size or as its valid region");
  if (wire_.has_color && in.pixels() > 0 && input.color() == nullptr)
    throw Error("input colour buffer is null");
  if (opts_.mode != Mode::over && (!in.depth || (in.pixels() > 0 && input.depth() == nullptr)))
    throw Error(std::string(to_string(opts_.mode)) +
                " mode needs a depth buffer, but the input image has none");
  const bool wants_output = opts_.gather ? my_part_ >= 0 : true;
  if (wants_output) {
    const ImageDesc& out = output.desc();
    const std::int64_t rows = opts_.gather ? part_rows(my_part_) : height_;
    if (out.width != width_ || out.height != rows)
      throw Error("output image is " + out.to_string() + " but the composite is " +
                  std::to_string(width_) + "x" + std::to_string(height_) +
                  (opts_.parts.empty()
                       ? (opts_.gather ? " (the root needs a full-size output)" : "")
                       : " (result part " + std::to_string(my_part_) + " is " +
                             std::to_string(width_) + "x" + std::to_string(rows) + ")"));
    if (wire_.has_color && out.pixels() > 0 && output.color() == nullptr)
      throw Error("output colour buffer is null");
    if (out.depth && out.pixels() > 0 && output.depth() == nullptr)
      throw Error("output depth buffer is null");
    if (opts_.mode == Mode::depth && !out.depth)
      throw Error("depth mode composites depth only, but the output image has no depth plane");
  }
  backend_->check_frame(input, output, wants_output);
  if (opts_.device == Device::gpu && !(full && valid == Rect::full(width_, height_)))
    throw Error(
        "on the GPU the input is a full-size image without a valid region (pixels "
        "outside it empty): got a " +
        in.to_string() + " input with valid region " + valid.to_string());
}

// --- piece exchange ---------------------------------------------------------------------------

void Compositor::publish(std::uint64_t stage) {
  backend_->flush();
  transport_->publish(stage);
}

void Compositor::send_piece(int peer, int tag, const PieceView& v, const WireFormat& w) {
  const PieceHeader& h = v.h;
  const bool sparse = pieces_ == Encoding::sparse;
  if (sparse) transport_->post_send(peer, tag + kHeader, cbytes_of(&h, sizeof h));
  pixels_sent_ += h.carried();
  if (sparse && h.carried() == 0) return;  // the header says it all
  if (h.runs) transport_->post_send(peer, tag + kRuns, cbytes_of(v.runs, h.run_bytes()));
  if (w.has_color) transport_->post_send(peer, tag + kColor, cbytes_of(v.color, h.color_bytes(w)));
  if (w.has_depth) transport_->post_send(peer, tag + kDepth, cbytes_of(v.depth, h.depth_bytes(w)));
}

void Compositor::post_payload(int peer, int tag, const PieceHeader& h, const WireFormat& w,
                              std::byte* runs, std::byte* color, std::byte* depth, Incoming& in) {
  in.count = 0;
  if (pieces_ == Encoding::sparse && h.carried() == 0) return;
  if (h.runs)
    in.parts[in.count++] = transport_->post_recv(peer, tag + kRuns, bytes_of(runs, h.run_bytes()));
  if (w.has_color)
    in.parts[in.count++] =
        transport_->post_recv(peer, tag + kColor, bytes_of(color, h.color_bytes(w)));
  if (w.has_depth)
    in.parts[in.count++] =
        transport_->post_recv(peer, tag + kDepth, bytes_of(depth, h.depth_bytes(w)));
}

void Compositor::post_payload(int peer, int tag, const PieceView& at, const WireFormat& w,
                              Incoming& in) {
  // A PieceView names where the bytes lie; receiving writes them there.
  post_payload(peer, tag, at.h, w,
               const_cast<std::byte*>(reinterpret_cast<const std::byte*>(at.runs)),
               const_cast<std::byte*>(at.color), const_cast<std::byte*>(at.depth), in);
}

void Compositor::wait_payload(Incoming& in) {
  for (int i = 0; i < in.count; ++i) transport_->wait(in.parts[i]);
  in.count = 0;
}

void Compositor::check_header(const PieceHeader& h, Range x, const WireFormat& w, int peer) const {
  const auto n = static_cast<std::uint64_t>(x.size());
  if (!valid_header(h, x, w))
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
  const bool sparse = pieces_ == Encoding::sparse;
  const PieceHeader h = sparse ? peer_headers(peer)[slot] : PieceHeader::dense_of(x.size());
  if (sparse) check_header(h, x, w, peer);
  transport_->count_bytes((sparse ? sizeof h : 0) + h.payload_bytes(w));
  pixels_sent_ += h.carried();
  const PieceView v = piece_at(w, h, peer_planes(peer), x, peer_runs(peer) + x.begin, true);
  check_runs(v, x);
  return v;
}

// Run words that overrun the range or name other than h.active pixels: a corrupt peer (the walk
// that blends them would cut them safely, but composite wrong pixels without a word).
void Compositor::check_runs(const PieceView& v, Range x) const {
  if (v.h.dense || v.h.runs == 0 || valid_runs(v.h, v.runs, x)) return;
  throw Error("rank " + std::to_string(rank_) + ": corrupt run words in a piece of " +
              std::to_string(x.size()) + " pixels (" + std::to_string(v.h.runs) + " words, " +
              std::to_string(v.h.active) + " active)");
}

PieceView Compositor::inbox_piece(int slot, const PieceHeader& h, Range x) {
  const std::byte* buf = backend_->slot(static_cast<std::size_t>(slot));
  const BufferLayout l = BufferLayout::of(h, wire_);
  const PieceView v{h, reinterpret_cast<const RunWord*>(buf + l.runs), buf + l.color,
                    buf + l.depth};
  check_runs(v, x);
  return backend_->received(wire_, v, x, slot);
}

// --- fold and rounds ---------------------------------------------------------------------------

void Compositor::run_fold() {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  const std::int64_t n = plan_.pixels;
  if (n == 0 || me.fold == RankPlan::Fold::none) return;
  const bool mapped = maps(me.fold_peer);
  const Range all{0, n};
  if (me.fold == RankPlan::Fold::send) {
    header_slot(0) = backend_->encode(wire_, all, pieces_, mapped);
    if (mapped) {
      publish(stage_fold());  // the receiver reads our image in place
      return;
    }
    const PieceView v = backend_->outgoing(wire_, header_slot(0), all);
    backend_->flush();
    send_piece(me.fold_peer, kFoldTag, v, wire_);
    transport_->wait_all();
    return;
  }
  backend_->blend_begin(all, 1, packed_before(0));
  if (mapped) {
    backend_->blend_add(wire_, peer_piece(me.fold_peer, 0, all, wire_, stage_fold()), false);
  } else {
    PieceHeader& h = in_headers_[0];
    if (pieces_ == Encoding::sparse) {
      transport_->wait(
          transport_->post_recv(me.fold_peer, kFoldTag + kHeader, bytes_of(&h, sizeof h)));
      check_header(h, all, wire_, me.fold_peer);
    } else {
      h = PieceHeader::dense_of(n);
    }
    std::byte* buf = backend_->slot(0);
    const BufferLayout l = BufferLayout::of(h, wire_);
    Incoming& in = incoming(0);
    post_payload(me.fold_peer, kFoldTag, h, wire_, buf + l.runs, buf + l.color, buf + l.depth, in);
    wait_payload(in);
    // The receiver is in front of its fold partner.
    backend_->blend_add(wire_, inbox_piece(0, h, all), false);
  }
  blended_ += static_cast<std::uint64_t>(backend_->blend_end());
  backend_->flush();
  transport_->wait_all();
}

void Compositor::run_round(int r, const ImageView& output) {
  const Round& rd = plan_.rank[static_cast<std::size_t>(rank_)].rounds[static_cast<std::size_t>(r)];
  const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
  const int k = static_cast<int>(rd.group.size());
  const bool sparse = pieces_ == Encoding::sparse;
  const int tag = round_tag(r);
  auto slot = [&](int m) { return m < rd.position ? m : m - 1; };
  auto peer = [&](int m) { return rd.group[static_cast<std::size_t>(m)]; };
  auto piece = [&](int m) { return rd.pieces[static_cast<std::size_t>(m)]; };
  auto messages = [&](int m) { return m != rd.position && !maps(peer(m)); };

  // Encode the pieces the other members keep, in place; stage the bytes of those that travel as
  // messages; tell memory peers theirs are ready.
  bool sends = false;
  for (int m = 0; m < k; ++m) {
    if (m == rd.position) continue;
    header_slot(round_slot(r, m)) = backend_->encode(wire_, piece(m), pieces_, maps(peer(m)));
    if (messages(m) && !piece(m).empty()) {
      outgoing_[static_cast<std::size_t>(m)] =
          backend_->outgoing(wire_, header_slot(round_slot(r, m)), piece(m));
      sends = true;
    }
  }
  if (mapped_)
    publish(stage_round(r));
  else if (sends)
    backend_->flush();

  // Message peers: post every receive (of headers when sparse), then every send, so all transfers
  // are in flight together.
  auto post_payload_of = [&](int m) {
    std::byte* buf = backend_->slot(static_cast<std::size_t>(slot(m)));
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
    if (!piece(m).empty()) send_piece(peer(m), tag, outgoing_[static_cast<std::size_t>(m)], wire_);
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
      v = inbox_piece(slot(m), in_headers_[static_cast<std::size_t>(m)], mine);
    }
    backend_->blend_add(wire_, v, m < rd.position);
  };
  if (!mine.empty()) {
    backend_->blend_begin(mine, k - 1, packed_before(r + 1));
    // The last blend of a pair may write this rank's result where the gather would copy it.
    if (k == 2)
      if (const auto out = result_destination(r, mine, output))
        wrote_result_ = backend_->blend_into(*out);
    for (int m = rd.position - 1; m >= 0; --m) take(m);
    for (int m = rd.position + 1; m < k; ++m) take(m);
    blended_ += static_cast<std::uint64_t>(backend_->blend_end());
  }
  // The receive buffers are reused next round: the backend's reads of them (a device copies them
  // asynchronously) end here.
  backend_->flush();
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

void Compositor::root_output_info(const ImageView& output, int* mine) const {
  std::fill_n(mine, 4, 0);
  if (my_part_ >= 0) {
    mine[0] = output.desc().depth && opts_.mode != Mode::over;
    mine[1] = static_cast<int>(output.desc().color);
    mine[3] = !lent_output(output) ? 0 : output.color() ? 1 : 2;  // 2: no colour wanted
#ifdef NUMACOMP_HAVE_CUDA
    if (opts_.device == Device::gpu) {
      const void* at = output.color() ? static_cast<const void*>(output.color())
                                      : static_cast<const void*>(output.depth());
      mine[2] = at && memory_space(at) == MemorySpace::device;
    }
#endif
  }
}

const int* Compositor::root_info(int p) const {
  return root_info_.data() + (opts_.parts.empty() ? 0 : 4 * part_root(p));
}

std::optional<ImageView> Compositor::result_destination(int r, Range mine,
                                                        const ImageView& output) {
  if (!opts_.gather || r != plan_.rounds() - 1 || mine.empty() || mine != owned())
    return std::nullopt;
  // The result part that holds all of mine.
  int p = 0;
  while (p < static_cast<int>(part_ranges_.size()) &&
         intersect(mine, part_ranges_[static_cast<std::size_t>(p)]) != mine)
    ++p;
  if (p == static_cast<int>(part_ranges_.size())) return std::nullopt;
  // The bytes the result holds are the working planes' as they are (decode_own copies them).
  if (!wire_.identity() || codec_.quantised() || opts_.mode == Mode::depth) return std::nullopt;
  const int* info = root_info(p);
  const bool with_depth = info[0] != 0;
  if (!(result_wire(with_depth) == wire_) || static_cast<ColorFormat>(info[1]) != opts_.precision ||
      info[2] != 0)
    return std::nullopt;
  auto at = [&](const ImageView& o) -> std::optional<ImageView> {
    if ((wire_.has_color && o.color() == nullptr) || (with_depth && o.depth() == nullptr))
      return std::nullopt;
    return ImageView(ImageDesc{width_, part_rows(p), opts_.precision, with_depth}, o.color(),
                     with_depth ? o.depth() : nullptr);
  };
  const int root = part_root(p);
  if (root == rank_) return at(output);
  if (info[3] != 1 || !maps(root)) return std::nullopt;
  return at(result_at(transport_->peer_memory_for_write(root), p, true, with_depth));
}

bool Compositor::result_slots_differ() const {
  if (wire_.identity() || !wire_.has_color) return false;
  const int roots = opts_.parts.empty() ? 1 : static_cast<int>(opts_.parts.size());
  for (int p = 0; p < roots; ++p) {
    const WireFormat g = result_wire(root_info(p)[0] != 0);
    if (!g.identity() && g.color_bytes() != wire_.color_bytes()) return true;
  }
  return false;
}

// Every memory peer that read pieces of this rank in its rounds has blended its last round.
void Compositor::await_readers() {
  for (const Round& rd : plan_.rank[static_cast<std::size_t>(rank_)].rounds)
    for (const int m : rd.group)
      if (m != rank_ && maps(m)) transport_->await(m, stage_read());
}

void Compositor::gather(const ImageView& output) {
  const int nparts = static_cast<int>(part_ranges_.size());
  // The result (encoded here, or landing on a root) in wider wire slots than the rounds' covers
  // bytes of pieces that peers may still be reading (see the top of the file).
  if (result_slots_differ()) await_readers();

  // This rank's part of each other root's result. Sends are posted here and completed at the end
  // (a root's own receives come first, so two roots sending to each other never wait on each
  // other); parts written into or read from mapped memory are published once, before the root's
  // side below.
  bool publish_parts = false, sends = false;
  for (int p = 0; p < nparts; ++p) {
    const int root = part_root(p);
    const Range x = intersect(owned(), part_ranges_[static_cast<std::size_t>(p)]);
    if (root == rank_ || x.empty()) continue;
    const int* pi = root_info(p);
    const bool with_depth = pi[0] != 0;
    const WireFormat g = result_wire(with_depth);
    if (pi[3] != 0 && maps(root)) {
      // Decoded as the root would decode it, into the root's memory (by the last blend itself
      // where it could); published when written.
      const std::int64_t n =
          wrote_result_ ? backend_->carried_into()
                        : backend_->decode_own(g, x,
                                               result_at(transport_->peer_memory_for_write(root), p,
                                                         pi[3] == 1, with_depth),
                                               with_depth);
      transport_->count_bytes(static_cast<std::uint64_t>(n) * g.pixel_bytes());
      pixels_sent_ += static_cast<std::uint64_t>(n);
      publish_parts = true;
      continue;
    }
    // A root that reads our memory reads the piece in place: with runs, only its active pixels.
    const bool mapped = maps(root);
    header_slot(gather_slot(p)) = backend_->encode(g, x, pieces_, mapped);
    if (mapped) {
      publish_parts = true;  // the root reads it in place
      continue;
    }
    const PieceView v = backend_->outgoing(g, header_slot(gather_slot(p)), x);
    backend_->flush();
    send_piece(root, kGatherTag, v, g);
    sends = true;
  }
  if (publish_parts) publish(stage_gather());
  if (my_part_ >= 0) gather_root(my_part_, output, root_info(my_part_));
  if (sends) transport_->wait_all();
}

void Compositor::gather_root(int p, const ImageView& output, const int* info) {
  const bool with_depth = info[0] != 0;
  const ColorFormat out_fmt = static_cast<ColorFormat>(info[1]);
  const bool output_on_device = info[2] != 0;
  // The root's output is its lent result: every rank that maps the root writes its own part.
  const bool lent = info[3] != 0;
  const WireFormat g = result_wire(with_depth);
  const Range band = part_ranges_[static_cast<std::size_t>(p)];
  const bool sparse = pieces_ == Encoding::sparse;
  const int gs = gather_slot(p);

  // Message peers' results land in the root's own working planes at their range (which the root
  // no longer needs, and which no memory peer reads any more: see the top of the file), or in the
  // backend's host staging; memory peers' are read in place. Every piece is then decoded into the
  // output.
  auto result_of = [&](int r) {
    return intersect(plan_.rank[static_cast<std::size_t>(r)].result, band);
  };
  auto message_peer = [&](int r) { return r != rank_ && !result_of(r).empty() && !maps(r); };
  // A dense piece whose bytes the output stores as they are (working format, float depth, rows in
  // order, host memory) lands straight in the output and is not decoded; other pieces land in the
  // working planes and are decoded into the output below.
  const bool output_as_wire = g.identity() && !codec_.quantised() && maps_.out_rows.empty() &&
                              opts_.mode != Mode::depth && out_fmt == opts_.precision &&
                              !output_on_device;
  auto post_payload_of = [&](int r) {
    const Range x = result_of(r);
    const PieceHeader& h = in_headers_[static_cast<std::size_t>(r)];
    if (output_as_wire && h.dense) {
      const auto at = static_cast<std::size_t>(x.begin - band.begin);
      post_payload(r, kGatherTag, h, g, nullptr, output.color() + at * bytes_per_pixel(out_fmt),
                   with_depth ? reinterpret_cast<std::byte*>(output.depth() + at) : nullptr,
                   incoming(r));
      return;
    }
    post_payload(r, kGatherTag, backend_->landing(g, h, x), g, incoming(r));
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
  const Range own = intersect(owned(), band);
  if (!own.empty() && !wrote_result_) backend_->decode_own(g, own, output, with_depth);
  for (int r : plan_.virtual_ranks) {
    const Range x = result_of(r);
    if (r == rank_ || x.empty() || !maps(r) || lent) continue;
    backend_->decode(g, peer_piece(r, gs, x, g, stage_gather()), x, output, with_depth);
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
    const PieceHeader& h = in_headers_[static_cast<std::size_t>(r)];
    const PieceView v = backend_->received(g, backend_->landing(g, h, x), x, -1);
    backend_->decode(g, v, x, output, with_depth);
  }
  // The parts the mapped ranks wrote themselves.
  if (lent)
    for (int r : plan_.virtual_ranks)
      if (r != rank_ && !result_of(r).empty() && maps(r)) transport_->await(r, stage_gather());
  if (output.desc().depth && !with_depth) backend_->clear_depth(output);
}

void Compositor::run_one_pass(const ImageView& output) {
  // The other ranks' part: their staged input is complete and stays as it is until the frame's
  // closing agreement, which the root joins only once its pass is done.
  if (rank_ != opts_.root) {
    publish(stage_gather());
    return;
  }
  const std::int64_t n = plan_.pixels;
  const std::size_t px = wire_.pixel_bytes();  // the device's wire is the working format
  for (int r = 0; r < size_; ++r) {
    if (r == rank_) {
      pass_sources_[static_cast<std::size_t>(r)] = staged_;
      continue;
    }
    transport_->await(r, stage_gather());
    pass_sources_[static_cast<std::size_t>(r)] = peer_planes(r);
    // What crosses between ranks: every peer's pixels, read in place by this pass.
    transport_->count_bytes(static_cast<std::uint64_t>(n) * px);
    pixels_sent_ += static_cast<std::uint64_t>(n);
  }
  blended_ += static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(size_ - 1);
  const int* info = root_info(0);
  const bool with_depth = info[0] != 0;
  // The pass writes the output itself where it is device memory in the working format; else it
  // writes the working planes, which are then decoded into the output as a gathered result is.
  if (info[2] != 0 && static_cast<ColorFormat>(info[1]) == opts_.precision) {
    backend_->run_pass(program_, pass_sources_, output);
    return;
  }
  backend_->run_pass(program_, pass_sources_, work_);
  backend_->decode_own(result_wire(with_depth), Range{0, n}, output, with_depth);
  if (output.desc().depth && !with_depth) backend_->clear_depth(output);
}

bool Compositor::lent_output(const ImageView& output) const {
  if (result_.desc().pixels() == 0 || output.desc().color != result_.desc().color) return false;
  if (output.color() != nullptr)
    return output.color() == result_.color() &&
           (output.depth() == nullptr || output.depth() == result_.depth());
  return output.depth() != nullptr && output.depth() == result_.depth();
}

ImageView Compositor::result_at(std::byte* base, int p, bool with_colour, bool with_depth) const {
  return ImageView(ImageDesc{width_, part_rows(p), opts_.precision, with_depth},
                   with_colour ? base + layout_->result_color : nullptr,
                   with_depth ? reinterpret_cast<float*>(base + layout_->result_depth) : nullptr);
}

void Compositor::write_owned(const ImageView& output) {
  const Range x = owned();
  if (x.empty()) return;
  const bool with_depth = output.desc().depth && opts_.mode != Mode::over;
  const WireFormat g = result_wire(with_depth);
  // Through the wire format, as a gathered result would be, so both agree bit for bit.
  backend_->decode_own(g, x, output, with_depth);
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output) {
  return composite(input, output, Rect::full(width_, height_));
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output,
                                 const Rect& valid) {
  const watchdog::Step step("compositing a frame");
  ++frame_;
  pixels_sent_ = blended_ = 0;
  FrameStats st;
  const std::uint64_t sent0 = transport_->bytes_sent();
  const double t0 = now_ms();
  // Loading checks the data itself (finite colour, and the promises of opaque and quantised
  // depth); those errors, like the arguments', must reach every rank before any of them waits on
  // a peer, so validation and loading share one agreement.
  std::int64_t active = 0;
  // Whether a root wants depth back, and in which colour format and memory, is known only to that
  // root: the roots' wishes travel with the agreement, each root's four values in its slot of
  // root_info_ (one slot without parts), zeros elsewhere.
  std::fill(root_info_.begin(), root_info_.end(), 0);
  ConstImageView loaded;  // what the backend loaded (the input, or its sanitised copy)
  auto load = [&] {
    if (abstain_) throw Error(*abstain_);
    validate_frame(input, output, valid);
    if (opts_.gather && my_part_ >= 0)
      root_output_info(output,
                       root_info_.data() + (opts_.parts.empty() ? 0 : 4 * std::size_t(rank_)));
    const ConstImageView in =
        opts_.sanitize != Sanitize::off && wire_.has_color
            ? sanitized_input(input, wire_.color, opts_.sanitize, valid, sanitized_)
            : input;
    loaded = in;
    if (one_pass_)
      staged_ = backend_->stage_for_pass(in, rank_ == opts_.root);
    else
      active = backend_->load(in, valid, first_blend(), packed_by_load(), defer_check_);
  };
  const std::span<int> wishes = opts_.gather ? std::span<int>(root_info_) : std::span<int>();
  if (defer_check_) {
    std::string err;
    try {
      load();
    } catch (const std::exception& e) {
      err = error_message(e);
    }
    try {
      agree_on_error(comm_, err, wishes, host_max_.get());
    } catch (const CollectiveError&) {
      // Some rank failed: the others check what they left to the first blend, so that the
      // frame's error names the ranks and the pixels that checking in the load names.
      if (err.empty()) err = load_error(loaded, valid);
      agree_on_error(comm_, err, {}, host_max_.get());
      throw Error("internal error: a failed agreement found no error when agreeing again");
    }
  } else if (!lone_load_) {
    agree(comm_, load, wishes, host_max_.get());
  }
  double t1 = t0;
  std::string err;
  wrote_result_ = false;
  try {
    // Without the agreement, a rank whose load fails gives up on the frame (below) like one that
    // fails in a round: the root, the only rank that waits on others, stops waiting for it, and
    // the closing agreement reports its error on every rank before the root writes any output.
    if (lone_load_) load();
    if (one_pass_) {
      run_one_pass(output);
      backend_->flush();
      t1 = now_ms();
    } else {
      run_fold();
      if (plan_.rank[static_cast<std::size_t>(rank_)].fold != RankPlan::Fold::send) {
        for (int r = 0; r < plan_.rounds(); ++r) {
          run_round(r, output);
          if (r == 0 && defer_check_) agree_on_first_blend(loaded, valid, active);
        }
      } else if (defer_check_) {
        agree_on_first_blend(loaded, valid, active);
      }
      if (transport_->maps_any_memory()) publish(stage_read());
      backend_->flush();
      t1 = now_ms();
      if (opts_.gather)
        gather(output);
      else
        write_owned(output);
    }
    backend_->flush();
  } catch (const CollectiveError&) {
    // The agreement after the first round failed on every rank: no output was written. As after
    // a failed closing agreement, every rank's stage is this frame's last before the next frame.
    backend_->drain();
    end_failed_frame();
    throw;
  } catch (const PeerFailed&) {
    backend_->drain();
    if (!agreement_) throw;
    transport_->fail();  // a peer's own error is the one to report; release our waiters too
  } catch (const std::exception& e) {
    backend_->drain();
    if (!agreement_) throw;
    err = error_message(e);
    transport_->fail();  // peers waiting for this rank stop now, not at their timeout
  }
  if (agreement_) {
    // After a failed frame every rank's stage is set to this frame's last before any rank starts
    // the next frame.
    try {
      agree_on_error(comm_, err, {}, host_max_.get());
    } catch (...) {
      end_failed_frame();
      throw;
    }
  }
  if (t1 == t0) t1 = now_ms();
  st.composite_ms = t1 - t0;
  const double t2 = now_ms();
  st.gather_ms = t2 - t1;
  st.frame_ms = t2 - t0;
  st.bytes_sent = transport_->bytes_sent() - sent0;
  st.active_pixels = static_cast<std::uint64_t>(active);
  st.pixels_sent = pixels_sent_;
  st.blended_pixels = st.max_blended_pixels = blended_;
  return st;
}

void Compositor::end_failed_frame() {
  transport_->publish(stage_gather());
  const watchdog::Step wait("waiting for every rank after a failed frame");
  MPI_Barrier(comm_);
}

std::string Compositor::load_error(const ConstImageView& in, const Rect& valid) {
  try {
    backend_->load(in, valid, first_blend(), packed_by_load(), false);
  } catch (const std::exception& e) {
    return error_message(e);
  }
  return "";
}

void Compositor::agree_on_first_blend(const ConstImageView& in, const Rect& valid,
                                      std::int64_t& active) {
  active += backend_->deferred_active();
  std::string err;
  if (backend_->deferred_failed()) {
    // The frame fails: the working image is loaded again, in order, for the load's own error
    // (peers may still read pieces of it; nobody uses what they read).
    backend_->flush();
    err = load_error(in, valid);
    if (err.empty())
      err =
          "internal error: the first blend found input pixels that break a promise, which "
          "loading them again did not find";
  }
  agree_on_error(comm_, err, {}, host_max_.get());
}

void Compositor::abstain(const std::string& reason) {
  abstain_ = &reason;
  try {
    composite(ConstImageView{}, ImageView{}, Rect{});
  } catch (...) {
    abstain_ = nullptr;
    throw;
  }
  abstain_ = nullptr;
  throw Error("internal error: a frame this rank abstained from succeeded");
}

FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local) {
  FrameStats out;
  double t[3] = {local.composite_ms, local.gather_ms, local.frame_ms};
  MPI_Allreduce(MPI_IN_PLACE, t, 3, MPI_DOUBLE, MPI_MAX, comm);
  std::uint64_t b[4] = {local.bytes_sent, local.active_pixels, local.pixels_sent,
                        local.blended_pixels};
  MPI_Allreduce(MPI_IN_PLACE, b, 4, MPI_UINT64_T, MPI_SUM, comm);
  std::uint64_t mx = local.max_blended_pixels;
  MPI_Allreduce(MPI_IN_PLACE, &mx, 1, MPI_UINT64_T, MPI_MAX, comm);
  out.composite_ms = t[0];
  out.gather_ms = t[1];
  out.frame_ms = t[2];
  out.bytes_sent = b[0];
  out.active_pixels = b[1];
  out.pixels_sent = b[2];
  out.blended_pixels = b[3];
  out.max_blended_pixels = mx;
  return out;
}

}  // namespace numacomp
