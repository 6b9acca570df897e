#include "collectives/compositor.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "runtime/config.hpp"
#include "runtime/error.hpp"

namespace numacomp {

// Execution of a plan. Each rank's working image lives in memory its transport exposes. A group
// member is reached one of two ways, chosen per pair by the transport:
//  - messages: this rank posts receives of its kept piece from the member and sends the member its
//    piece, then blends the received copies;
//  - mapped memory: this rank reads its kept piece straight out of the member's working image and
//    blends it in the same pass (no copy, no message).
// Memory peers synchronise through progress stages (Transport::publish/await). Within a frame,
// stage_loaded: input converted; stage_ready: fold blended; stage_round(r): round r blended. A
// reader of round r waits for the member's previous stage. The ranges are safe without further
// locking: in round r a rank writes only its kept piece and peers read only their own kept pieces
// from it, which are disjoint; round r+1 writes inside the round-r kept piece, which no peer read
// in round r. A barrier ends every frame that used mapped memory, so no rank's next load_input
// overwrites memory a peer (or the gathering root) is still reading.

namespace {

// Tags on the compositor's private communicator: rounds use 2r (colour) and 2r+1 (depth).
constexpr int kFoldTag = 1 << 20;
constexpr int kGatherTag = (1 << 20) + 2;

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::span<std::byte> bytes_of(void* p, std::size_t n) {
  return {static_cast<std::byte*>(p), n};
}

// A string every rank must agree on for the compositor to be well defined.
std::string fingerprint(std::int64_t w, std::int64_t h, const CompositeOptions& o) {
  std::string s = std::to_string(w) + "x" + std::to_string(h) + " " +
                  std::string(to_string(o.mode)) + " " + std::string(to_string(o.precision)) + " " +
                  o.strategy.to_string() + " root " + std::to_string(o.root) +
                  (o.gather ? " gather" : " distributed") + " transport " + o.transport + " order";
  for (int r : o.order) s += " " + std::to_string(r);
  return s;
}

// Copies colour only (depth planes untouched) for pixels [b, e) between two planes of one size.
void convert_color(ColorFormat from, const std::byte* src, ColorFormat to, std::byte* dst,
                   std::int64_t w, std::int64_t h, std::int64_t b, std::int64_t e) {
  convert(ConstImageView(ImageDesc{w, h, from, false}, src, nullptr),
          ImageView(ImageDesc{w, h, to, false}, dst, nullptr), b, e);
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
    agree(comm_, [&] {
      if (width < 0 || height < 0)
        throw Error("image size " + std::to_string(width) + "x" + std::to_string(height) +
                    " is negative");
      if (opts.root < 0 || opts.root >= size_)
        throw Error("root " + std::to_string(opts.root) +
                    " is not a rank of this communicator (0.." + std::to_string(size_ - 1) + ")");
      if (opts_.transport != "auto" && opts_.transport != "mpi" && opts_.transport != "shm")
        throw Error("unknown transport '" + opts_.transport + "' (expected auto, mpi or shm)");
      plan_ = make_plan(size_, resolve_k(opts.strategy, size_), opts.order, width * height);
    });
    // Every rank passed its own checks; now make sure they all asked for the same thing.
    const std::uint64_t h = std::hash<std::string>{}(fingerprint(width, height, opts_));
    std::uint64_t lo = h, hi = h;
    MPI_Allreduce(MPI_IN_PLACE, &lo, 1, MPI_UINT64_T, MPI_MIN, comm_);
    MPI_Allreduce(MPI_IN_PLACE, &hi, 1, MPI_UINT64_T, MPI_MAX, comm_);
    if (lo != hi)
      throw CollectiveError(
          "ranks disagree on the compositing setup (image size, mode, precision, strategy, order, "
          "root, gather or "
          "transport); this rank has: " +
          fingerprint(width, height, opts_));
    opts_.order = plan_.order;
    transport_ =
        make_transport(comm_, opts_.transport, env.virtual_hosts, env.timeout_s, env.log_transport);
  } catch (...) {
    transport_.reset();
    MPI_Comm_free(&comm_);
    throw;
  }
  mapped_ = transport_->maps_any_memory();

  // The working image: colour plane, then the depth plane on a cache-line boundary.
  const ImageDesc wd{width, height, opts.precision, opts.mode == Mode::z};
  depth_offset_ = (wd.color_bytes() + 63) / 64 * 64;
  std::byte* mem = transport_->expose(depth_offset_ + wd.depth_bytes());
  work_ = ImageView(wd, mem, wd.depth ? reinterpret_cast<float*>(mem + depth_offset_) : nullptr);

  // Receive buffers for message peers, sized once: one per other group member, each as large as
  // the largest piece this rank keeps in any round; a fold receiver needs a whole image.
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
  color_in_.resize(members);
  depth_in_.resize(opts.mode == Mode::z ? members : 0);
  for (auto& b : color_in_)
    b.resize(static_cast<std::size_t>(largest) * bytes_per_pixel(opts.precision));
  for (auto& b : depth_in_) b.resize(static_cast<std::size_t>(largest));
}

Compositor::~Compositor() {
  transport_.reset();
  if (comm_ != MPI_COMM_NULL) MPI_Comm_free(&comm_);
}

Range Compositor::owned() const {
  return plan_.rank[static_cast<std::size_t>(rank_)].result;
}

void Compositor::validate_frame(const ConstImageView& input, const ImageView& output) const {
  const ImageDesc& in = input.desc();
  if (in.width != width_ || in.height != height_)
    throw Error("input image is " + in.to_string() + " but the compositor was set up for " +
                std::to_string(width_) + "x" + std::to_string(height_));
  if (in.pixels() > 0 && input.color() == nullptr) throw Error("input colour buffer is null");
  if (opts_.mode == Mode::z && (!in.depth || (in.pixels() > 0 && input.depth() == nullptr)))
    throw Error("z mode needs a depth buffer, but the input image has none");
  const bool wants_output = opts_.gather ? rank_ == opts_.root : true;
  if (wants_output) {
    const ImageDesc& out = output.desc();
    if (out.width != width_ || out.height != height_)
      throw Error("output image is " + out.to_string() + " but the composite is " +
                  std::to_string(width_) + "x" + std::to_string(height_) +
                  (opts_.gather ? " (the root needs a full-size output)" : ""));
    if (out.pixels() > 0 && output.color() == nullptr) throw Error("output colour buffer is null");
    if (out.depth && out.pixels() > 0 && output.depth() == nullptr)
      throw Error("output depth buffer is null");
  }
}

void Compositor::load_input(const ConstImageView& input) {
  convert(input, work_);
  if (opts_.mode == Mode::z) {
    // NaN depth means "no fragment": map it to +infinity so the depth test never sees NaN.
    float* z = work_.depth();
    for (std::int64_t i = 0, n = work_.desc().pixels(); i < n; ++i)
      if (std::isnan(z[i])) z[i] = kEmptyDepth;
  }
}

void Compositor::run_fold() {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  const std::int64_t n = plan_.pixels;
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  const bool z = opts_.mode == Mode::z;
  if (n == 0 || me.fold == RankPlan::Fold::none) return;
  const bool mapped = transport_->maps_memory(me.fold_peer);
  const std::size_t color_bytes = static_cast<std::size_t>(n) * bpp,
                    depth_bytes = z ? static_cast<std::size_t>(n) * 4 : 0;
  if (me.fold == RankPlan::Fold::send) {
    if (mapped) return;  // the receiver reads our image in place
    transport_->post_send(me.fold_peer, kFoldTag, bytes_of(work_.color(), color_bytes));
    if (z) transport_->post_send(me.fold_peer, kFoldTag + 1, bytes_of(work_.depth(), depth_bytes));
    transport_->wait_all();
    return;
  }
  const std::byte* c;
  const float* d = nullptr;
  if (mapped) {
    transport_->await(me.fold_peer, stage_loaded());
    c = peer_color(me.fold_peer);
    if (z) d = peer_depth(me.fold_peer);
    transport_->count_bytes(color_bytes + depth_bytes);
  } else {
    const auto rc =
        transport_->post_recv(me.fold_peer, kFoldTag, bytes_of(color_in_[0].data(), color_bytes));
    if (z)
      transport_->wait(transport_->post_recv(me.fold_peer, kFoldTag + 1,
                                             bytes_of(depth_in_[0].data(), depth_bytes)));
    transport_->wait(rc);
    c = color_in_[0].data();
    if (z) d = depth_in_[0].data();
  }
  // The receiver is in front of its fold partner.
  if (z)
    blend_z(opts_.precision, work_.color(), work_.depth(), c, d, work_.color(), work_.depth(), n);
  else
    blend_over(opts_.precision, work_.color(), c, work_.color(), n);
  transport_->wait_all();
}

void Compositor::run_round(int r) {
  const Round& rd = plan_.rank[static_cast<std::size_t>(rank_)].rounds[static_cast<std::size_t>(r)];
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  const bool z = opts_.mode == Mode::z;
  const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
  const std::size_t kept = static_cast<std::size_t>(mine.size());
  const int k = static_cast<int>(rd.group.size());
  auto slot = [&](int m) { return static_cast<std::size_t>(m < rd.position ? m : m - 1); };
  auto peer = [&](int m) { return rd.group[static_cast<std::size_t>(m)]; };
  const std::uint64_t prev = r == 0 ? stage_ready() : stage_round(r - 1);

  // Message peers: post every receive, then every send, so all transfers are in flight together.
  std::vector<Transport::Request> rc(static_cast<std::size_t>(k), -1),
      rz(static_cast<std::size_t>(k), -1);
  for (int m = 0; m < k; ++m) {
    if (m == rd.position || transport_->maps_memory(peer(m))) continue;
    if (kept > 0) {
      rc[static_cast<std::size_t>(m)] =
          transport_->post_recv(peer(m), 2 * r, bytes_of(color_in_[slot(m)].data(), kept * bpp));
      if (z)
        rz[static_cast<std::size_t>(m)] = transport_->post_recv(
            peer(m), 2 * r + 1, bytes_of(depth_in_[slot(m)].data(), kept * sizeof(float)));
    }
    const Range pc = rd.pieces[static_cast<std::size_t>(m)];
    if (pc.empty()) continue;
    const std::size_t len = static_cast<std::size_t>(pc.size());
    transport_->post_send(
        peer(m), 2 * r,
        bytes_of(work_.color() + static_cast<std::size_t>(pc.begin) * bpp, len * bpp));
    if (z)
      transport_->post_send(peer(m), 2 * r + 1,
                            bytes_of(work_.depth() + pc.begin, len * sizeof(float)));
  }

  // Blend in a fixed order, independent of arrival, so results are reproducible: the members in
  // front of this rank from nearest to farthest (each goes in front of the accumulator), then the
  // members behind it from nearest to farthest (each goes behind). The accumulator is this rank's
  // own piece of its working image.
  std::byte* acc_c = work_.color() + static_cast<std::size_t>(mine.begin) * bpp;
  float* acc_z = z ? work_.depth() + mine.begin : nullptr;
  const std::int64_t n = mine.size();
  auto take = [&](int m) {
    const std::byte* c;
    const float* d = nullptr;
    if (transport_->maps_memory(peer(m))) {
      transport_->await(peer(m), prev);
      c = peer_color(peer(m)) + static_cast<std::size_t>(mine.begin) * bpp;
      if (z) d = peer_depth(peer(m)) + mine.begin;
      transport_->count_bytes(kept * (bpp + (z ? sizeof(float) : 0)));
    } else {
      transport_->wait(rc[static_cast<std::size_t>(m)]);
      if (z) transport_->wait(rz[static_cast<std::size_t>(m)]);
      c = color_in_[slot(m)].data();
      if (z) d = depth_in_[slot(m)].data();
    }
    if (z && m < rd.position)
      blend_z(opts_.precision, c, d, acc_c, acc_z, acc_c, acc_z, n);
    else if (z)
      blend_z(opts_.precision, acc_c, acc_z, c, d, acc_c, acc_z, n);
    else if (m < rd.position)
      blend_over(opts_.precision, c, acc_c, acc_c, n);
    else
      blend_over(opts_.precision, acc_c, c, acc_c, n);
  };
  if (kept > 0) {
    for (int m = rd.position - 1; m >= 0; --m) take(m);
    for (int m = rd.position + 1; m < k; ++m) take(m);
  }
  transport_->wait_all();
  if (mapped_) transport_->publish(stage_round(r));
}

void Compositor::gather(const ImageView& output) {
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  // Whether the root wants depth back, and in which colour format, is known only to the root.
  int root_info[2] = {0, 0};
  if (rank_ == opts_.root) {
    root_info[0] = output.desc().depth && opts_.mode == Mode::z;
    root_info[1] = static_cast<int>(output.desc().color);
  }
  MPI_Bcast(root_info, 2, MPI_INT, opts_.root, comm_);
  const bool with_depth = root_info[0] != 0;
  const ColorFormat out_fmt = static_cast<ColorFormat>(root_info[1]);
  const bool direct = out_fmt == opts_.precision;

  if (rank_ != opts_.root) {
    const Range x = owned();
    if (x.empty() || transport_->maps_memory(opts_.root)) return;  // a mapped root reads in place
    const std::size_t len = static_cast<std::size_t>(x.size());
    transport_->post_send(
        opts_.root, kGatherTag,
        bytes_of(work_.color() + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
    if (with_depth)
      transport_->post_send(opts_.root, kGatherTag + 1,
                            bytes_of(work_.depth() + x.begin, len * sizeof(float)));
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
    transport_->post_recv(r, kGatherTag,
                          bytes_of(dst_c + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
    if (with_depth)
      transport_->post_recv(r, kGatherTag + 1,
                            bytes_of(output.depth() + x.begin, len * sizeof(float)));
  }
  auto place = [&](const std::byte* color, const float* depth, Range x) {
    convert_color(opts_.precision, color, out_fmt, output.color(), width_, height_, x.begin, x.end);
    if (with_depth) std::copy(depth + x.begin, depth + x.end, output.depth() + x.begin);
  };
  const Range own = owned();
  if (!own.empty()) place(work_.color(), work_.depth(), own);
  for (int r : plan_.virtual_ranks) {
    const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
    if (r == rank_ || x.empty() || !transport_->maps_memory(r)) continue;
    transport_->await(r, stage_done());
    place(peer_color(r), with_depth ? peer_depth(r) : nullptr, x);
    transport_->count_bytes(static_cast<std::uint64_t>(x.size()) *
                            (bpp + (with_depth ? sizeof(float) : 0)));
  }
  transport_->wait_all();
  if (!direct)
    for (int r : plan_.virtual_ranks) {
      const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
      if (r != rank_ && !x.empty() && !transport_->maps_memory(r))
        convert_color(opts_.precision, work_.color(), out_fmt, output.color(), width_, height_,
                      x.begin, x.end);
    }
  if (output.desc().depth && !with_depth)
    std::fill_n(output.depth(), output.desc().pixels(), kEmptyDepth);
}

void Compositor::write_owned(const ImageView& output) {
  const Range x = owned();
  if (x.empty()) return;
  convert_color(opts_.precision, work_.color(), output.desc().color, output.color(), width_,
                height_, x.begin, x.end);
  if (!output.desc().depth) return;
  if (opts_.mode == Mode::z)
    std::copy(work_.depth() + x.begin, work_.depth() + x.end, output.depth() + x.begin);
  else
    std::fill(output.depth() + x.begin, output.depth() + x.end, kEmptyDepth);
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output) {
  agree(comm_, [&] { validate_frame(input, output); });
  ++frame_;
  FrameStats st;
  const std::uint64_t sent0 = transport_->bytes_sent();
  const double t0 = now_ms();
  load_input(input);
  if (mapped_) transport_->publish(stage_loaded());
  run_fold();
  if (mapped_) transport_->publish(stage_ready());
  if (plan_.rank[static_cast<std::size_t>(rank_)].fold != RankPlan::Fold::send)
    for (int r = 0; r < plan_.rounds(); ++r) run_round(r);
  const double t1 = now_ms();
  if (opts_.gather)
    gather(output);
  else
    write_owned(output);
  if (mapped_) MPI_Barrier(comm_);
  st.composite_ms = t1 - t0;
  st.gather_ms = now_ms() - t1;
  st.bytes_sent = transport_->bytes_sent() - sent0;
  return st;
}

FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local) {
  FrameStats out;
  double t[2] = {local.composite_ms, local.gather_ms};
  MPI_Allreduce(MPI_IN_PLACE, t, 2, MPI_DOUBLE, MPI_MAX, comm);
  std::uint64_t b = local.bytes_sent;
  MPI_Allreduce(MPI_IN_PLACE, &b, 1, MPI_UINT64_T, MPI_SUM, comm);
  out.composite_ms = t[0];
  out.gather_ms = t[1];
  out.bytes_sent = b;
  return out;
}

}  // namespace numacomp
