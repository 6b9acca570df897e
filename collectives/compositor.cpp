#include "collectives/compositor.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "runtime/error.hpp"

namespace numacomp {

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
                  (o.gather ? " gather" : " distributed") + " order";
  for (int r : o.order) s += " " + std::to_string(r);
  return s;
}

}  // namespace

Compositor::Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height,
                       const CompositeOptions& opts)
    : width_(width), height_(height), opts_(opts) {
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
      plan_ = make_plan(size_, resolve_k(opts.strategy, size_), opts.order, width * height);
    });
    // Every rank passed its own checks; now make sure they all asked for the same thing.
    const std::uint64_t h = std::hash<std::string>{}(fingerprint(width, height, opts));
    std::uint64_t lo = h, hi = h;
    MPI_Allreduce(MPI_IN_PLACE, &lo, 1, MPI_UINT64_T, MPI_MIN, comm_);
    MPI_Allreduce(MPI_IN_PLACE, &hi, 1, MPI_UINT64_T, MPI_MAX, comm_);
    if (lo != hi)
      throw CollectiveError(
          "ranks disagree on the compositing setup (image size, mode, precision, strategy, "
          "order, root or gather); this rank has: " +
          fingerprint(width, height, opts));
  } catch (...) {
    MPI_Comm_free(&comm_);
    throw;
  }
  opts_.order = plan_.order;
  transport_ = make_mpi_transport(comm_);
  work_ = Image(ImageDesc{width, height, opts.precision, opts.mode == Mode::z});

  // Receive buffers, sized once: one per other group member, each as large as the largest piece
  // this rank keeps in any round; the fold receiver needs a whole image in buffer 0.
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  std::size_t members = me.fold == RankPlan::Fold::receive ? 1 : 0;
  std::int64_t largest = me.fold == RankPlan::Fold::receive ? plan_.pixels : 0;
  for (const Round& rd : me.rounds) {
    members = std::max(members, rd.group.size() - 1);
    largest = std::max(largest, rd.pieces[static_cast<std::size_t>(rd.position)].size());
  }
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
  convert(input, work_.view());
  if (opts_.mode == Mode::z) {
    // NaN depth means "no fragment": map it to +infinity so the depth test never sees NaN.
    float* z = work_.view().depth();
    for (std::int64_t i = 0, n = work_.desc().pixels(); i < n; ++i)
      if (std::isnan(z[i])) z[i] = kEmptyDepth;
  }
}

void Compositor::run_fold() {
  const RankPlan& me = plan_.rank[static_cast<std::size_t>(rank_)];
  const ImageView w = work_.view();
  const std::size_t n = static_cast<std::size_t>(plan_.pixels),
                    bpp = bytes_per_pixel(opts_.precision);
  if (n == 0) return;
  const bool z = opts_.mode == Mode::z;
  if (me.fold == RankPlan::Fold::send) {
    transport_->post_send(me.fold_peer, kFoldTag, bytes_of(w.color(), n * bpp));
    if (z)
      transport_->post_send(me.fold_peer, kFoldTag + 1, bytes_of(w.depth(), n * sizeof(float)));
    transport_->wait_all();
  } else if (me.fold == RankPlan::Fold::receive) {
    const auto rc =
        transport_->post_recv(me.fold_peer, kFoldTag, bytes_of(color_in_[0].data(), n * bpp));
    if (z) {
      const auto rz = transport_->post_recv(me.fold_peer, kFoldTag + 1,
                                            bytes_of(depth_in_[0].data(), n * sizeof(float)));
      transport_->wait(rz);
    }
    transport_->wait(rc);
    // The receiver is in front of its fold partner.
    if (z)
      blend_z(opts_.precision, w.color(), w.depth(), color_in_[0].data(), depth_in_[0].data(),
              w.color(), w.depth(), static_cast<std::int64_t>(n));
    else
      blend_over(opts_.precision, w.color(), color_in_[0].data(), w.color(),
                 static_cast<std::int64_t>(n));
    transport_->wait_all();
  }
}

void Compositor::run_round(int r) {
  const Round& rd = plan_.rank[static_cast<std::size_t>(rank_)].rounds[static_cast<std::size_t>(r)];
  const ImageView w = work_.view();
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  const bool z = opts_.mode == Mode::z;
  const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
  const std::size_t kept = static_cast<std::size_t>(mine.size());
  const int k = static_cast<int>(rd.group.size());
  auto slot = [&](int m) { return static_cast<std::size_t>(m < rd.position ? m : m - 1); };

  // Post every receive, then every send, so all transfers of the round are in flight together.
  std::vector<Transport::Request> rc(static_cast<std::size_t>(k), -1),
      rz(static_cast<std::size_t>(k), -1);
  if (kept > 0)
    for (int m = 0; m < k; ++m) {
      if (m == rd.position) continue;
      const int peer = rd.group[static_cast<std::size_t>(m)];
      rc[static_cast<std::size_t>(m)] =
          transport_->post_recv(peer, 2 * r, bytes_of(color_in_[slot(m)].data(), kept * bpp));
      if (z)
        rz[static_cast<std::size_t>(m)] = transport_->post_recv(
            peer, 2 * r + 1, bytes_of(depth_in_[slot(m)].data(), kept * sizeof(float)));
    }
  for (int m = 0; m < k; ++m) {
    const Range pc = rd.pieces[static_cast<std::size_t>(m)];
    if (m == rd.position || pc.empty()) continue;
    const int peer = rd.group[static_cast<std::size_t>(m)];
    const std::size_t len = static_cast<std::size_t>(pc.size());
    transport_->post_send(
        peer, 2 * r, bytes_of(w.color() + static_cast<std::size_t>(pc.begin) * bpp, len * bpp));
    if (z)
      transport_->post_send(peer, 2 * r + 1, bytes_of(w.depth() + pc.begin, len * sizeof(float)));
  }

  // Blend in a fixed order, independent of arrival, so results are reproducible: the members in
  // front of this rank from nearest to farthest (each goes in front of the accumulator), then the
  // members behind it from nearest to farthest (each goes behind). The accumulator is this rank's
  // own piece of its working image.
  std::byte* acc_c = w.color() + static_cast<std::size_t>(mine.begin) * bpp;
  float* acc_z = z ? w.depth() + mine.begin : nullptr;
  const std::int64_t n = mine.size();
  auto take = [&](int m) {
    transport_->wait(rc[static_cast<std::size_t>(m)]);
    const std::byte* c = color_in_[slot(m)].data();
    if (z) {
      transport_->wait(rz[static_cast<std::size_t>(m)]);
      const float* d = depth_in_[slot(m)].data();
      if (m < rd.position)
        blend_z(opts_.precision, c, d, acc_c, acc_z, acc_c, acc_z, n);
      else
        blend_z(opts_.precision, acc_c, acc_z, c, d, acc_c, acc_z, n);
    } else if (m < rd.position) {
      blend_over(opts_.precision, c, acc_c, acc_c, n);
    } else {
      blend_over(opts_.precision, acc_c, c, acc_c, n);
    }
  };
  if (kept > 0) {
    for (int m = rd.position - 1; m >= 0; --m) take(m);
    for (int m = rd.position + 1; m < k; ++m) take(m);
  }
  transport_->wait_all();
}

void Compositor::gather(const ImageView& output) {
  const std::size_t bpp = bytes_per_pixel(opts_.precision);
  // Whether the root wants depth back, and in which colour format, is known only to the root.
  int root_info[2] = {0, 0};
  if (rank_ == opts_.root)
    root_info[0] = output.desc().depth && opts_.mode == Mode::z,
    root_info[1] = static_cast<int>(output.desc().color);
  MPI_Bcast(root_info, 2, MPI_INT, opts_.root, comm_);
  const bool with_depth = root_info[0] != 0;
  const bool direct = static_cast<ColorFormat>(root_info[1]) == opts_.precision;

  const ImageView w = work_.view();
  if (rank_ == opts_.root) {
    // Receive straight into the output when formats match, else into the (full-size) working
    // image and convert once at the end.
    std::byte* dst_c = direct ? output.color() : w.color();
    float* dst_z = with_depth ? output.depth() : nullptr;
    for (int r : plan_.virtual_ranks) {
      const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
      if (r == rank_ || x.empty()) continue;
      const std::size_t len = static_cast<std::size_t>(x.size());
      transport_->post_recv(r, kGatherTag,
                            bytes_of(dst_c + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
      if (with_depth)
        transport_->post_recv(r, kGatherTag + 1, bytes_of(dst_z + x.begin, len * sizeof(float)));
    }
    const Range own = owned();
    if (!own.empty()) convert(work_.view(), output, own.begin, own.end);
    transport_->wait_all();
    if (!direct)
      for (int r : plan_.virtual_ranks) {
        const Range x = plan_.rank[static_cast<std::size_t>(r)].result;
        if (r != rank_ && !x.empty()) {
          // convert() copies depth too; keep the received depth by converting colour only.
          const ImageDesc cd{width_, height_, opts_.precision, false};
          const ImageDesc od{width_, height_, output.desc().color, false};
          convert(ConstImageView(cd, w.color(), nullptr), ImageView(od, output.color(), nullptr),
                  x.begin, x.end);
        }
      }
    if (output.desc().depth && !with_depth)
      std::fill_n(output.depth(), output.desc().pixels(), kEmptyDepth);
  } else {
    const Range x = owned();
    if (!x.empty()) {
      const std::size_t len = static_cast<std::size_t>(x.size());
      transport_->post_send(
          opts_.root, kGatherTag,
          bytes_of(w.color() + static_cast<std::size_t>(x.begin) * bpp, len * bpp));
      if (with_depth)
        transport_->post_send(opts_.root, kGatherTag + 1,
                              bytes_of(w.depth() + x.begin, len * sizeof(float)));
      transport_->wait_all();
    }
  }
}

void Compositor::write_owned(const ImageView& output) {
  const Range x = owned();
  if (x.empty()) return;
  if (opts_.mode == Mode::z && output.desc().depth) {
    convert(work_.view(), output, x.begin, x.end);
  } else {
    const ImageDesc cd{width_, height_, opts_.precision, false};
    const ImageDesc od{width_, height_, output.desc().color, false};
    convert(ConstImageView(cd, work_.view().color(), nullptr),
            ImageView(od, output.color(), nullptr), x.begin, x.end);
    if (output.desc().depth)
      std::fill(output.depth() + x.begin, output.depth() + x.end, kEmptyDepth);
  }
}

FrameStats Compositor::composite(const ConstImageView& input, const ImageView& output) {
  agree(comm_, [&] { validate_frame(input, output); });
  FrameStats st;
  const std::uint64_t sent0 = transport_->bytes_sent();
  const double t0 = now_ms();
  load_input(input);
  run_fold();
  for (int r = 0; r < plan_.rounds(); ++r)
    if (plan_.rank[static_cast<std::size_t>(rank_)].fold != RankPlan::Fold::send) run_round(r);
  const double t1 = now_ms();
  if (opts_.gather)
    gather(output);
  else
    write_owned(output);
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
