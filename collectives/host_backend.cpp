// The host pixel backend: the working image lies in host memory the transport exposes, pixels go
// through the wire codec's kernels (collectives/sparse.hpp), and large loads, blends and decodes
// are shared among the rank's threads (OpenMP). Messages are sent straight from the working
// planes and received into plain buffers or, for the gather, into the working planes.
#include <algorithm>
#include <array>
#include <cstring>
#include <exception>
#include <optional>
#include <stdexcept>

#include "collectives/backend.hpp"
#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/sanitize.hpp"
#ifdef NUMACOMP_HAVE_CUDA
#include "collectives/cuda/device.hpp"
#endif

namespace numacomp {

namespace {

// Regions below this many pixels stay on one thread: a parallel region costs microseconds.
constexpr std::int64_t kParallelPixels = 1 << 16;
// The most streams of working memory the first blend walks at once to read the input in its own
// order (HostBackend::input_order): each is two streams (the peer's piece and the accumulator)
// beside the input's one, and a core's prefetchers follow about a dozen.
constexpr int kMaxStreams = 4;
// The blocks in which a load that leaves the first blend's own pixels unread (OwnCheck) decides
// whether to, from three of their pixels (three cache lines in 128).
constexpr std::int64_t kProbedBlock = 512;

// The part of dense piece v, over r, that covers x (within r).
PieceView dense_part(const WireFormat& w, const PieceView& v, Range r, Range x) {
  const auto off = static_cast<std::size_t>(x.begin - r.begin);
  PieceView part = v;
  part.h = PieceHeader::dense_of(x.size());
  if (v.color) part.color = v.color + off * w.color_bytes();
  if (v.depth) part.depth = v.depth + off * w.depth_bytes();
  return part;
}

class HostBackend final : public PixelBackend {
 public:
  HostBackend(const CompositeOptions& o, const WireFormat& wire, const DepthCodec& codec,
              std::int64_t width, std::int64_t height, const RowMaps& maps, int threads)
      : wire_(wire),
        codec_(codec),
        opaque_(o.opaque),
        check_finite_(o.sanitize == Sanitize::off),
        far_(o.far_depth),
        track_(o.encoding == Encoding::sparse),
        width_(width),
        height_(height),
        rows_(maps.rows),
        row_of_(maps.row_of),
        out_rows_(maps.out_rows),
        threads_(threads) {
    from_.width = width;
    from_.rows = &rows_;
  }

  void attach(std::byte* exposed, const ExposedLayout& layout) override {
    planes_ = layout.planes(exposed);
    runs_ = layout.runs_of(exposed);
  }
  void reserve(std::size_t slots, std::size_t bytes, bool) override {
    inbox_.resize(slots);
    for (auto& b : inbox_) b.resize(bytes);
  }
  std::byte* slot(std::size_t i) override { return inbox_[i].data(); }

  void check_frame(const ConstImageView& input, const ImageView& output,
                   bool wants_output) const override {
#ifdef NUMACOMP_HAVE_CUDA
    // GPU memory handed to the host path would be read as host memory.
    if (!cuda_usable()) return;
    const void* in = input.color() ? static_cast<const void*>(input.color()) : input.depth();
    const void* out = output.color() ? static_cast<void*>(output.color()) : output.depth();
    if (in && memory_space(in) == MemorySpace::device)
      throw Error("the input is in GPU memory, but this compositor runs on the CPU (device cpu)");
    if (wants_output && out && memory_space(out) == MemorySpace::device)
      throw Error("the output is in GPU memory, but this compositor runs on the CPU (device cpu)");
#else
    (void)input, (void)output, (void)wants_output;
#endif
  }
  std::int64_t load(const ConstImageView& input, const Rect& valid, Range first_blend,
                    std::optional<Range> keep, bool defer) override;
  bool deferred_failed() const override {
    return check_finite_ && check_.failed.load(std::memory_order_relaxed);
  }
  std::int64_t deferred_active() const override {
    return check_.active.load(std::memory_order_relaxed);
  }

  PieceHeader encode(const WireFormat& w, Range x, Encoding e, bool in_place) override {
    settle(x);
    return encode_piece(w, planes_, valid_, x, runs_ + x.begin, e, in_place, packed(w, x));
  }
  PieceView outgoing(const WireFormat& w, const PieceHeader& h, Range x) override {
    settle(x);
    return piece_at(w, h, planes_, x, runs_ + x.begin);
  }
  PieceView landing(const WireFormat& w, const PieceHeader& h, Range x) override {
    return piece_at(w, h, planes_, x, runs_ + x.begin);
  }
  PieceView received(const WireFormat&, const PieceView& v, Range, int) override {
    return v;
  }

  void blend_begin(Range mine, int sources, std::optional<Range> keep) override {
    mine_ = mine;
    blended_ = 0;
    sources_ = sources;
    added_ = 0;
    into_ = false;
    packing(mine, keep);
  }
  bool blend_into(const ImageView& out) override {
    if (sources_ != 1 || !wire_.identity() || keep_) return false;
    into_ = true;
    out_ = Planes{out.color(), out.depth()};
    carried_ = 0;
    return true;
  }
  std::int64_t carried_into() const override {
    return carried_;
  }
  void blend_add(const WireFormat& w, const PieceView& v, bool front) override {
    // The first piece blended onto borrowed pixels reads them from the input (and settles those
    // it does not reach): after it, nothing is borrowed.
    const Lender* from = valid_.lends() ? &from_ : nullptr;
    if (from) {
      settle({lent_.begin, std::min(lent_.end, mine_.begin)});
      settle({std::max(lent_.begin, mine_.end), lent_.end});
    }
    // Unchecked pixels are looked at by blend_piece; a blend into the output reads them settled.
    if (deferred_ && into_) settle(mine_);
    OwnCheck* check = deferred_ && !into_ ? &check_ : nullptr;
    deferred_ = false;
    if (into_) {
      // Straight into the output: nothing of mine_ is settled, the working planes keep no copy.
      std::int64_t blended = 0, carried = 0;
      for_blend_parts(w, v, mine_, from, [&](const PieceView& part, Range x) {
        const BlendOut st =
            blend_piece_out(w, part, planes_, valid_, x, front, from, out_, width_, out_rows_);
#pragma omp atomic
        blended += st.blended;
#pragma omp atomic
        carried += st.carried;
      });
      blended_ += blended;
      carried_ += carried;
      ++added_;
      return;
    }
    // The last piece blended writes what the next stage sends packed.
    const std::optional<Range> keep = ++added_ == sources_ ? keep_ : std::nullopt;
    std::int64_t blended = 0;
    for_blend_parts(w, v, mine_, from, [&](const PieceView& part, Range x) {
      const std::int64_t n = blend_piece(w, part, planes_, valid_, x, front, from, keep, check);
#pragma omp atomic
      blended += n;
    });
    blended_ += blended;
    if (from) valid_.end_lending();
  }
  std::int64_t blend_end() override {
    if (into_) {
      // Borrowed pixels outside mine_ were settled before the blend; those inside it went into
      // the output.
      valid_.end_lending();
      into_ = false;
    } else {
      end_lending();
    }
    return blended_;
  }

  void decode(const WireFormat& w, const PieceView& v, Range x, const ImageView& out,
              bool with_depth) override {
    settle(x);
    for_parts(w, v, x, [&](const PieceView& part, Range p) {
      decode_piece(w, codec_, part, p, out, out_rows_, with_depth);
    });
  }
  std::int64_t decode_own(const WireFormat& w, Range x, const ImageView& out,
                          bool with_depth) override {
    settle(x);
    std::int64_t carried = 0;
    for_ranges(x, [&](Range p) {
      const std::int64_t n =
          numacomp::decode_own(w, codec_, planes_, valid_, p, out, out_rows_, with_depth);
#pragma omp atomic
      carried += n;
    });
    return carried;
  }
  void clear_depth(const ImageView& out) override {
    std::fill_n(out.depth(), out.desc().pixels(), kEmptyDepth);
  }

 private:
  // Copies the borrowed pixels of x into the working planes (only the first blend reads them
  // from the input); end_lending does so for all of them and ends the lending.
  void settle(Range x) {
    if (!valid_.lends()) return;
    const Range r = intersect(x, lent_);
    if (r.empty()) return;
    if (deferred_)
      valid_.settle_checking(wire_, from_, planes_, r, check_);
    else
      valid_.settle(wire_, from_, planes_, r);
  }
  void end_lending() {
    settle(lent_);
    valid_.end_lending();
    deferred_ = false;
  }
  // The write stage now starting (the load, or a blend) covers `written`; with `keep`, it packs
  // the pixels outside it.
  void packing(Range written, std::optional<Range> keep) {
    written_ = written;
    keep_ = keep;
  }
  // Whether piece x, encoded in format w, was written packed by the last write stage. Pieces lie
  // wholly inside or outside the kept range (a round's pieces tile the range held before it).
  bool packed(const WireFormat& w, Range x) const {
    if (!keep_ || !(w == wire_) || x.empty() || x.begin < written_.begin || x.end > written_.end)
      return false;
    const bool inside = !intersect(x, *keep_).empty();
    if (inside && (x.begin < keep_->begin || x.end > keep_->end))
      throw std::logic_error("a piece straddles the range kept by the stage before it");
    return !inside;
  }
  template <class F>
  void in_parallel(int parts, F&& f);
  template <class F>
  void for_ranges(Range r, F&& f);
  template <class F>
  void for_parts(const WireFormat& w, const PieceView& v, Range r, F&& f);
  bool input_order(Range r);
  template <class F>
  void for_blend_parts(const WireFormat& w, const PieceView& v, Range r, const Lender* from, F&& f);

  WireFormat wire_;
  DepthCodec codec_;
  bool opaque_, check_finite_;
  float far_;
  bool track_;  // the valid mask tracks activity (for the sparse encoder)
  std::int64_t width_, height_;
  const std::vector<std::int64_t>& rows_;
  const std::vector<std::int64_t>& row_of_;
  const std::vector<std::int64_t>& out_rows_;
  int threads_;
  Planes planes_;
  RunWord* runs_ = nullptr;
  ValidMask valid_;  // which working pixels hold data this frame
  Range lent_;       // where this frame's pixels may be borrowed from the input
  Lender from_;      // where the input holds them (only read)
  // The borrowed pixels are unchecked (the load left them to the first blend, OwnCheck), and
  // what the blend found in them.
  bool deferred_ = false;
  OwnCheck check_;
  std::vector<std::vector<std::byte>> inbox_;
  Range mine_;
  bool into_ = false;  // this blend writes mine_ into out_ (blend_into)
  Planes out_;         // the whole output, rows as out_rows_ maps them
  std::int64_t carried_ = 0;
  std::int64_t blended_ = 0;
  int sources_ = 0, added_ = 0;
  Range written_;                   // what the last write stage (load or blend) covered
  std::optional<Range> keep_;       // what it did not pack (none: it packed nothing)
  std::vector<Range> order_, cut_;  // input_order's ranges; cut into one group a thread
  std::vector<std::size_t> group_;  // where each thread's group of cut_ starts
};

std::int64_t HostBackend::load(const ConstImageView& input, const Rect& valid, Range first_blend,
                               std::optional<Range> keep, bool defer) {
  packing(Range{0, width_ * height_}, keep);
  deferred_ = false;
  check_.reset();
  // A full-size input, possibly with rows at a pitch wider than the image, or the valid region's
  // pixels alone.
  const bool full = input.desc().width >= width_ && input.desc().height == height_;
  const std::int64_t pitch = full ? input.desc().width : valid.w;
  // The first blend reads this rank's pixels of its range straight from the input where that
  // equals loading them (load_active says where): those are neither copied
  // nor written.
  const bool lending = !first_blend.empty();
  lent_ = lending ? first_blend : Range{};
  // The first blend's own pixels may be left unread for that blend to look at (OwnCheck): rgba32f
  // over mode, input and working image alike (the wire's colour may be narrower), not the working
  // image itself.
  const bool unread = defer && lending && wire_.mode == Mode::over && wire_.alpha &&
                      wire_.work == ColorFormat::rgba32f &&
                      input.desc().color == ColorFormat::rgba32f && !opaque_ &&
                      input.color() != planes_.color && !valid.empty();
  // The working geometry (width, row map) is the Compositor's; the input's is this frame's.
  from_.planes = Planes{const_cast<std::byte*>(input.color()), const_cast<float*>(input.depth())};
  from_.stride = pitch;
  from_.x0 = full ? 0 : valid.x;
  from_.y0 = full ? 0 : valid.y;
  valid_.reset(width_ * height_, track_, lending, threads_ > 1);
  if (valid.empty()) return 0;
  // Non-finite colour is looked for while the pixels are read, not in a pass of its own; when
  // there is some, require_finite names it (a second look, on the error path only). It is also
  // the error reported first when the data breaks another promise (opacity, depth range).
  const bool check = check_finite_;
  // Rows, and pieces of long rows, are independent loads; large regions are shared among the
  // threads. An error in any of them makes the load run again in order, so the error reported
  // is always the first, as with one thread.
  constexpr std::int64_t kSegment = 1 << 14;
  const std::int64_t segs = (valid.w + kSegment - 1) / kSegment, items = valid.h * segs;
  // Rows read at a pitch (a tile of a wider framebuffer, or a valid region) are separate streams
  // of memory, which the hardware's prefetcher finds only after missing on each: the load asks
  // for their pixels ahead, and for the start of the next row before it loads a row.
  const bool pitched = full && pitch > valid.w;
  auto load_item = [&](std::int64_t it, bool& nonfinite) {
    const std::int64_t y = valid.y + it / segs, x0 = (it % segs) * kSegment;
    const std::int64_t len = std::min(kSegment, valid.w - x0);
    const std::int64_t row = row_of_.empty() ? y : row_of_[static_cast<std::size_t>(y)];
    const std::int64_t src = (full ? y * pitch + valid.x : (y - valid.y) * valid.w) + x0;
    if (pitched && x0 == 0 && y + 1 < valid.y + valid.h)
      prefetch_pixels(input, src + pitch, std::min(kLoadAhead, valid.w));
    const std::int64_t d = row * width_ + valid.x + x0;
    // [b, e) of the item's working pixels, loaded.
    auto span = [&](std::int64_t b, std::int64_t e, Range lend) -> std::int64_t {
      if (b >= e) return 0;
      const LoadStats st = load_active(wire_, codec_, opaque_, input, src + (b - d), planes_, b,
                                       e - b, valid_, check, far_, lend, keep_, pitched);
      nonfinite = nonfinite || st.nonfinite;
      return st.active;
    };
    if (!unread) return span(d, d + len, lent_);
    // The part in the first blend's range, in blocks: a block whose first, middle and last pixels
    // are active (most of a dense image, the inside of a rectangle) is left unread, valid and
    // borrowed; the others are loaded, and not lent (so every borrowed pixel is an unread one).
    // Loading finds background without a write and makes it stale, which the blend then neither
    // reads nor settles: for a block of background, reading it once here is the cheaper way.
    const std::int64_t lb = std::clamp(first_blend.begin, d, d + len);
    const std::int64_t le = std::clamp(first_blend.end, lb, d + len);
    auto probe = [&](std::int64_t i) {  // working pixel i's input colour has a channel not ±0
      std::uint32_t c[4];
      std::memcpy(c, input.color() + static_cast<std::size_t>(src + (i - d)) * sizeof c, sizeof c);
      return ((c[0] | c[1] | c[2] | c[3]) & 0x7fffffffu) != 0;
    };
    auto unread_block = [&](std::int64_t at) {
      const std::int64_t end = std::min(le, at + kProbedBlock);
      return probe(at) && probe(at + (end - at) / 2) && probe(end - 1);
    };
    std::int64_t active = span(d, lb, {});
    for (std::int64_t b = lb; b < le;) {
      const bool skip = unread_block(b);
      std::int64_t e = std::min(le, b + kProbedBlock);
      while (e < le && unread_block(e) == skip) e = std::min(le, e + kProbedBlock);
      if (skip) {
        valid_.set(b, e);
        valid_.lend(b, e);
      } else {
        active += span(b, e, {});
      }
      b = e;
    }
    return active + span(le, d + len, {});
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
        valid_.reset(width_ * height_, track_, lending, threads_ > 1);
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
  deferred_ = unread;
  return active;
}

// Calls f(i) for i in [0, parts) on the rank's threads. The first exception is rethrown once
// every call is done.
template <class F>
void HostBackend::in_parallel(int parts, F&& f) {
  std::exception_ptr error;
#pragma omp parallel for num_threads(threads_) schedule(static)
  for (int i = 0; i < parts; ++i) {
    try {
      f(i);
    } catch (...) {
#pragma omp critical(numacomp_part_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

// Calls f(part) for parts of range r: one per thread, in parallel, when r is large, else r
// whole. Part borders fall on multiples of 64 pixels, so threads rarely share a word of the valid
// mask.
template <class F>
void HostBackend::for_ranges(Range r, F&& f) {
  if (threads_ <= 1 || r.size() < kParallelPixels) return f(r);
  const std::int64_t step = (r.size() / threads_ + 63) / 64 * 64;
  const int parts = static_cast<int>((r.size() + step - 1) / step);
  in_parallel(parts, [&](int i) {
    f(Range{r.begin + i * step, std::min(r.end, r.begin + (i + 1) * step)});
  });
}

// Calls f(part, range) for parts of piece v over r: a dense piece split as for_ranges splits r
// (its pixels are contiguous on the wire, and every pixel is blended or decoded on its own, so the
// bytes do not depend on the split), a sparse one whole.
template <class F>
void HostBackend::for_parts(const WireFormat& w, const PieceView& v, Range r, F&& f) {
  if (!v.h.dense) return f(v, r);
  for_ranges(r, [&](Range x) { f(dense_part(w, v, r, x), x); });
}

// Where the working rows hold the image's rows out of order (a row map: interleaved rows, or the
// tiles of a grid stacked into one column, whose rows are pieces of the input's rows), the ranges
// of r in the order the input holds them: r's pieces of working rows, walked by image row, those
// that follow each other in working memory merged, into order_. True when that order differs
// from r's own and r's rows form at most kMaxStreams runs of working memory in it (the tiles of a
// grid's row of tiles, the interleaved row classes of r). A row map walked in working order reads
// the input in short stretches with jumps between them, and each jump costs the hardware
// prefetcher a new stream to find (one thread of a 2-core AMD EPYC blended 16 KiB stretches a jump
// apart in 1.45x the time of contiguous rows, docs/RESULTS.md); walked in the input's order the
// input is read as it lies, and the working memory in a few long streams.
bool HostBackend::input_order(Range r) {
  order_.clear();
  if (row_of_.empty() || r.empty()) return false;
  std::array<std::int64_t, kMaxStreams> ends{};
  int streams = 0;
  for (const std::int64_t k : row_of_) {
    const Range x = intersect(r, Range{k * width_, (k + 1) * width_});
    if (x.empty()) continue;
    int s = 0;
    while (s < streams && ends[static_cast<std::size_t>(s)] != x.begin) ++s;
    if (s == streams) {
      if (streams == kMaxStreams) return false;
      ++streams;
    }
    ends[static_cast<std::size_t>(s)] = x.end;
    if (!order_.empty() && order_.back().end == x.begin)
      order_.back().end = x.end;
    else
      order_.push_back(x);
  }
  return order_.size() > 1;
}

// Calls f(part, range) for parts of piece v over r, as for_parts does; for the first blend, which
// reads this rank's own pixels from the input (`from`), a dense piece in the input's order
// (input_order), each thread taking consecutive ranges of that order with about equal pixels.
// Every pixel is blended on its own, so the bytes do not depend on the order.
template <class F>
void HostBackend::for_blend_parts(const WireFormat& w, const PieceView& v, Range r,
                                  const Lender* from, F&& f) {
  if (!from || !v.h.dense || !input_order(r)) return for_parts(w, v, r, f);
  if (threads_ <= 1 || r.size() < kParallelPixels) {
    for (const Range& x : order_) f(dense_part(w, v, r, x), x);
    return;
  }
  // Cut order_ into one group a thread, borders on multiples of 64 pixels within a range.
  const std::int64_t step = (r.size() + threads_ - 1) / threads_;
  cut_.clear();
  group_.assign(1, 0);
  std::int64_t room = step;
  for (Range x : order_) {
    while (!x.empty()) {
      if (room <= 0) {
        group_.push_back(cut_.size());
        room = step;
      }
      const std::int64_t at =
          x.size() > room ? std::min(x.end, x.begin + (room + 63) / 64 * 64) : x.end;
      cut_.push_back(Range{x.begin, at});
      room -= at - x.begin;
      x.begin = at;
    }
  }
  group_.push_back(cut_.size());
  in_parallel(static_cast<int>(group_.size()) - 1, [&](int g) {
    for (std::size_t i = group_[static_cast<std::size_t>(g)];
         i < group_[static_cast<std::size_t>(g) + 1]; ++i)
      f(dense_part(w, v, r, cut_[i]), cut_[i]);
  });
}

}  // namespace

static std::size_t align_to(std::size_t n, std::size_t a) {
  return (n + a - 1) / a * a;
}

ExposedLayout ExposedLayout::of(const ImageDesc& work, const WireFormat& wire, bool sparse,
                                std::size_t header_slots, std::size_t align,
                                std::size_t tile_flags) {
  ExposedLayout l;
  const auto pixels = static_cast<std::size_t>(work.pixels());
  l.has_color = wire.has_color;
  l.has_depth = work.depth;
  l.has_wire_color = !wire.identity() && wire.has_color;
  l.has_wire_depth = !wire.identity() && wire.has_depth;
  l.color = 0;
  l.depth = align_to(wire.has_color ? work.color_bytes() : 0, align);
  l.wire_color = align_to(l.depth + work.depth_bytes(), align);
  // A wire colour slot holds every channel of the wire format: the gather's wire restores alpha
  // that an opaque scene's rounds leave out (Compositor::result_wire).
  l.wire_depth =
      align_to(l.wire_color + (l.has_wire_color ? pixels * bytes_per_pixel(wire.color) : 0), align);
  l.runs = align_to(l.wire_depth + (l.has_wire_depth ? pixels * wire.depth_bytes() : 0), align);
  l.has_tiles = tile_flags > 0;
  l.tiles = align_to(l.runs + (sparse ? pixels * sizeof(RunWord) : 0), align);
  l.headers = align_to(l.tiles + tile_flags, align);
  l.bytes = l.headers + header_slots * sizeof(PieceHeader);
  l.result_color = align_to(l.bytes, align);
  l.result_depth = align_to(l.result_color + work.color_bytes(), align);
  l.with_result = l.result_depth + work.depth_bytes();
  return l;
}

Planes PixelBackend::stage_for_pass(const ConstImageView&, bool) {
  throw Error("this pixel backend has no one-pass compositing");
}
void PixelBackend::run_pass(const PlanProgram&, const std::vector<Planes>&, const ImageView&) {
  throw Error("this pixel backend has no one-pass compositing");
}

std::unique_ptr<PixelBackend> make_host_backend(const CompositeOptions& o, const WireFormat& wire,
                                                const DepthCodec& codec, std::int64_t width,
                                                std::int64_t height, const RowMaps& maps,
                                                int threads) {
  return std::make_unique<HostBackend>(o, wire, codec, width, height, maps, threads);
}

}  // namespace numacomp
