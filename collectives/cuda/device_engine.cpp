#include "collectives/cuda/device_engine.hpp"

#include <cuda_runtime_api.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <utility>
#include <vector>

#include "collectives/cuda/blend_kernels.hpp"
#include "collectives/cuda/device.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"
#include "transport/cuda_ipc.hpp"
#include "transport/progress.hpp"

namespace numacomp {

namespace {

// Tags on the engine's communicator, as in the CPU engine: rounds use 2r (colour) and 2r+1 (depth).
constexpr int kFoldTag = 1 << 20;
constexpr int kGatherTag = (1 << 20) + 2;

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::size_t align_up(std::size_t n, std::size_t a) {
  return (n + a - 1) / a * a;
}

// Owning device and pinned host allocations; empty until allocated, freed on destruction.
class DeviceMem {
 public:
  DeviceMem() = default;
  explicit DeviceMem(std::size_t bytes) {
    if (bytes) NUMACOMP_CUDA_CHECK(cudaMalloc(&p_, bytes));
  }
  ~DeviceMem() {
    if (p_) cudaFree(p_);
  }
  DeviceMem(DeviceMem&& o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
  DeviceMem& operator=(DeviceMem&& o) noexcept {
    std::swap(p_, o.p_);
    return *this;
  }
  std::byte* get() const { return static_cast<std::byte*>(p_); }

 private:
  void* p_ = nullptr;
};

class PinnedMem {
 public:
  PinnedMem() = default;
  explicit PinnedMem(std::size_t bytes) {
    if (bytes) NUMACOMP_CUDA_CHECK(cudaMallocHost(&p_, bytes));
  }
  ~PinnedMem() {
    if (p_) cudaFreeHost(p_);
  }
  PinnedMem(PinnedMem&& o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
  PinnedMem& operator=(PinnedMem&& o) noexcept {
    std::swap(p_, o.p_);
    return *this;
  }
  std::byte* get() const { return static_cast<std::byte*>(p_); }

 private:
  void* p_ = nullptr;
};

std::span<std::byte> bytes_of(void* p, std::size_t n) {
  return {static_cast<std::byte*>(p), n};
}

std::string fingerprint(std::int64_t w, std::int64_t h, const Plan& plan, const CompositeOptions& o,
                        const DeviceEngineConfig& c) {
  return std::to_string(w) + "x" + std::to_string(h) + " " + std::string(to_string(o.mode)) + " " +
         std::string(to_string(o.precision)) + " root " + std::to_string(o.root) +
         (o.gather ? " gather" : " distributed") + " transport " + c.transport + " hosts " +
         std::to_string(c.virtual_hosts) + (c.copy_then_blend ? " copy" : " read") + "\n" +
         plan.to_text();
}

}  // namespace

struct DeviceEngine::Impl {
  MPI_Comm comm = MPI_COMM_NULL;
  int rank = 0, size = 1;
  std::int64_t width = 0, height = 0, pixels = 0;
  CompositeOptions opts;
  DeviceEngineConfig cfg;
  Plan plan;
  bool z = false;           // a depth plane travels: z and depth mode
  bool depth_only = false;  // depth mode: no colour travels (bpp is 0)
  std::size_t bpp = 0;
  std::size_t depth_offset = 0;  // of the depth plane in every rank's exposed buffer
  std::unique_ptr<CudaIpcTransport> tx;
  cudaStream_t stream = nullptr;
  std::byte* work = nullptr;  // exposed device memory: colour, then depth at depth_offset
  std::uint64_t frame = 0;

  // Staging, allocated at construction only where the plan needs it.
  std::vector<DeviceMem> dev_slot;   // per group member: its piece on this device
  std::vector<PinnedMem> host_slot;  // per group member: its piece received over MPI
  PinnedMem host_image;              // a full working image in host memory: sends, gather
  std::size_t slot_pixels = 0;
  DeviceMem out_stage;  // full-size image of the output format, for converting to host outputs
  ColorFormat out_stage_format = ColorFormat::rgba8;

  ~Impl() {
    tx.reset();  // closes the peers' mappings, frees the exposed memory (a host barrier)
    if (stream) cudaStreamDestroy(stream);
  }

  const RankPlan& me() const { return plan.rank[static_cast<std::size_t>(rank)]; }
  bool mapped(int peer) const { return tx->maps_memory(peer); }
  float* work_z() const { return reinterpret_cast<float*>(work + depth_offset); }
  const std::byte* peer_color(int peer) const { return tx->peer_memory(peer); }
  const float* peer_depth(int peer) const {
    return reinterpret_cast<const float*>(tx->peer_memory(peer) + depth_offset);
  }
  std::size_t px_bytes() const { return bpp + (z ? sizeof(float) : 0); }
  std::byte* host_c(std::int64_t at) const {
    return host_image.get() + static_cast<std::size_t>(at) * bpp;
  }
  float* host_z(std::int64_t at) const {
    return reinterpret_cast<float*>(host_image.get() + static_cast<std::size_t>(pixels) * bpp) + at;
  }
  float* slot_z(std::byte* slot) const {
    return reinterpret_cast<float*>(slot + align_up(slot_pixels * bpp, 256));
  }
  void sync() const { NUMACOMP_CUDA_CHECK(cudaStreamSynchronize(stream)); }

  void setup_staging();
  void validate_frame(const ConstImageView& input, const ImageView& output) const;
  void load_input(const ConstImageView& input);
  void run_fold(std::uint64_t base);
  void run_round(int r, std::uint64_t base);
  void gather(const ImageView& output, std::uint64_t base);
  void write_owned(const ImageView& output);
  void emit(Range x, const std::byte* src_c, const float* src_z, bool with_depth,
            const ImageView& output);
  void copy_host_to_slot(std::byte* host, std::byte* slot, std::size_t n);
};

DeviceEngine::DeviceEngine(MPI_Comm comm, const Plan& plan, const CompositeOptions& opts,
                           std::int64_t width, std::int64_t height,
                           const DeviceEngineConfig& config)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.comm = comm;
  MPI_Comm_rank(comm, &m.rank);
  MPI_Comm_size(comm, &m.size);
  m.width = width;
  m.height = height;
  m.pixels = width * height;
  m.opts = opts;
  m.cfg = config;
  if (m.cfg.transport.empty()) m.cfg.transport = opts.transport.empty() ? "auto" : opts.transport;
  m.plan = plan;
  m.z = opts.mode != Mode::over;
  m.depth_only = opts.mode == Mode::depth;
  agree(comm, [&] {
    if (width < 0 || height < 0)
      throw Error("image size " + std::to_string(width) + "x" + std::to_string(height) +
                  " is negative");
    if (plan.ranks != m.size)
      throw Error("the plan is for " + std::to_string(plan.ranks) +
                  " ranks but the communicator has " + std::to_string(m.size));
    if (plan.pixels != m.pixels)
      throw Error("the plan is for " + std::to_string(plan.pixels) + " pixels but the image has " +
                  std::to_string(m.pixels));
    if (opts.root < 0 || opts.root >= m.size)
      throw Error("root " + std::to_string(opts.root) + " is not a rank of this communicator (0.." +
                  std::to_string(m.size - 1) + ")");
    if (opts.mode != Mode::z && opts.mode != Mode::over && opts.mode != Mode::depth)
      throw Error("the device engine composites in z, over or depth mode, not " +
                  std::string(to_string(opts.mode)));
    // The dense path of the CPU engine: what it sends is the working image itself.
    if (opts.encoding != Encoding::dense) throw Error("the device engine sends dense pieces only");
    if (opts.wire_color && *opts.wire_color != opts.precision)
      throw Error("the device engine sends colour at the working precision only");
    if (opts.wire_depth != DepthWire::f32) throw Error("the device engine sends float depth only");
    if (opts.opaque || opts.interleave)
      throw Error("the device engine supports neither opaque colour nor interleaved rows");
    const std::string& t = m.cfg.transport;
    if (t != "auto" && t != "cuda" && t != "mpi" && t != "shm")
      throw Error("unknown transport '" + t + "' for GPU images (expected auto, cuda, mpi or shm)");
    plan.validate();
    m.bpp = m.depth_only ? 0 : bytes_per_pixel(opts.precision);
    if (!cuda_usable())
      throw Error("the device engine needs a usable GPU: " + cuda_unusable_reason());
  });
  const std::uint64_t h = std::hash<std::string>{}(fingerprint(width, height, plan, opts, m.cfg));
  std::uint64_t lo = h, hi = h;
  MPI_Allreduce(MPI_IN_PLACE, &lo, 1, MPI_UINT64_T, MPI_MIN, comm);
  MPI_Allreduce(MPI_IN_PLACE, &hi, 1, MPI_UINT64_T, MPI_MAX, comm);
  if (lo != hi)
    throw CollectiveError(
        "ranks disagree on the device compositing setup (image size, plan, mode, precision, root, "
        "gather or transport); this rank has: " +
        fingerprint(width, height, plan, opts, m.cfg));

  const bool ipc = m.cfg.transport == "auto" || m.cfg.transport == "cuda";
  m.tx = std::make_unique<CudaIpcTransport>(comm, m.cfg.virtual_hosts, m.cfg.timeout_s, ipc);
  // One allocation holds colour and depth, so one IPC handle maps both.
  m.depth_offset = align_up(static_cast<std::size_t>(m.pixels) * m.bpp, 256);
  const std::size_t bytes =
      m.depth_offset + (m.z ? static_cast<std::size_t>(m.pixels) * sizeof(float) : 0);
  m.work = m.tx->expose(bytes);

  agree(comm, [&] {
    if (m.cfg.transport == "cuda")
      for (int p = 0; p < m.size; ++p)
        if (p != m.rank && m.tx->same_host(p) && !m.mapped(p))
          throw Error("transport cuda: rank " + std::to_string(m.rank) +
                      " cannot map the memory of rank " + std::to_string(p) + ": " + m.tx->path(p));
    // A blocking stream: the engine's work is ordered after the caller's work on the legacy
    // default stream (a render kernel, a cudaMemcpy), as a cudaMemcpy would be.
    NUMACOMP_CUDA_CHECK(cudaStreamCreateWithFlags(&m.stream, cudaStreamDefault));
    m.setup_staging();
  });
  if (m.cfg.log_transport) {
    const std::string text = m.tx->describe_all();
    if (m.rank == 0) std::fprintf(stderr, "numacomp: device transport:\n%s", text.c_str());
  }
}

DeviceEngine::~DeviceEngine() = default;

void DeviceEngine::Impl::setup_staging() {
  const RankPlan& rp = me();
  // Same sizing rule as the CPU engine: one slot per other group member, as large as the largest
  // piece this rank keeps; the fold receiver needs a whole image in slot 0.
  std::size_t members = rp.fold == RankPlan::Fold::receive ? 1 : 0;
  std::int64_t largest = rp.fold == RankPlan::Fold::receive ? pixels : 0;
  bool staged = rp.fold != RankPlan::Fold::none && !mapped(rp.fold_peer);
  for (const Round& rd : rp.rounds) {
    members = std::max(members, rd.group.size() - 1);
    largest = std::max(largest, rd.pieces[static_cast<std::size_t>(rd.position)].size());
    for (int g : rd.group)
      if (g != rank && !mapped(g)) staged = true;
  }
  slot_pixels = static_cast<std::size_t>(largest);
  const std::size_t slot_bytes =
      align_up(slot_pixels * bpp, 256) + (z ? slot_pixels * sizeof(float) : 0);
  if (staged || cfg.copy_then_blend)
    for (std::size_t i = 0; i < members; ++i) dev_slot.emplace_back(slot_bytes);
  if (staged)
    for (std::size_t i = 0; i < members; ++i) host_slot.emplace_back(slot_bytes);

  // The full-size host image: the sending side of every staged transfer, and the root's landing
  // place for staged results.
  bool host_image_needed = staged;
  if (opts.gather) {
    if (rank == opts.root) {
      for (int r : plan.virtual_ranks)
        if (r != rank && !mapped(r) && !plan.rank[static_cast<std::size_t>(r)].result.empty())
          host_image_needed = true;
    } else if (!rp.result.empty() && !mapped(opts.root)) {
      host_image_needed = true;
    }
  }
  if (host_image_needed) host_image = PinnedMem(static_cast<std::size_t>(pixels) * px_bytes());
}

void DeviceEngine::Impl::copy_host_to_slot(std::byte* host, std::byte* slot, std::size_t n) {
  NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(slot, host, n * bpp, cudaMemcpyHostToDevice, stream));
  if (z)
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(slot_z(slot), slot_z(host), n * sizeof(float),
                                        cudaMemcpyHostToDevice, stream));
}

void DeviceEngine::Impl::validate_frame(const ConstImageView& input,
                                        const ImageView& output) const {
  const ImageDesc& in = input.desc();
  if (in.width != width || in.height != height)
    throw Error("input image is " + in.to_string() + " but the device engine was set up for " +
                std::to_string(width) + "x" + std::to_string(height));
  // Depth mode reads no colour, so the input's may be null.
  if (!depth_only && in.pixels() > 0 && input.color() == nullptr)
    throw Error("input colour buffer is null");
  if (z && (!in.depth || (in.pixels() > 0 && input.depth() == nullptr)))
    throw Error(std::string(to_string(opts.mode)) +
                " mode needs a depth buffer, but the input image has none");
  if (!depth_only && in.pixels() > 0 && memory_space(input.color()) != MemorySpace::device)
    throw Error(
        "the device engine's input colour is not in device memory (upload it first, "
        "e.g. with DeviceImage, or use the CPU Compositor)");
  if (z && in.pixels() > 0 && memory_space(input.depth()) != MemorySpace::device)
    throw Error("the device engine's input depth is not in device memory");
  const bool wants_output = opts.gather ? rank == opts.root : true;
  if (wants_output) {
    const ImageDesc& out = output.desc();
    if (out.width != width || out.height != height)
      throw Error("output image is " + out.to_string() + " but the composite is " +
                  std::to_string(width) + "x" + std::to_string(height) +
                  (opts.gather ? " (the root needs a full-size output)" : ""));
    if (!depth_only && out.pixels() > 0 && output.color() == nullptr)
      throw Error("output colour buffer is null");
    if (out.depth && out.pixels() > 0 && output.depth() == nullptr)
      throw Error("output depth buffer is null");
    if (depth_only && !out.depth)
      throw Error("depth mode composites depth only, but the output image has no depth plane");
  }
}

void DeviceEngine::Impl::load_input(const ConstImageView& input) {
  if (!depth_only)
    cuda_convert_color(input.desc().color, input.color(), opts.precision, work, pixels, stream);
  // NaN depth means "no fragment": map it to +infinity so the depth test never sees NaN.
  if (z) cuda_copy_depth(input.depth(), work_z(), pixels, stream);
}

void DeviceEngine::Impl::run_fold(std::uint64_t base) {
  const RankPlan& rp = me();
  const std::size_t n = static_cast<std::size_t>(pixels);
  if (rp.fold == RankPlan::Fold::send) {
    if (!mapped(rp.fold_peer) && n > 0) {
      NUMACOMP_CUDA_CHECK(
          cudaMemcpyAsync(host_c(0), work, n * bpp, cudaMemcpyDeviceToHost, stream));
      if (z)
        NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_z(0), work_z(), n * sizeof(float),
                                            cudaMemcpyDeviceToHost, stream));
      sync();
      tx->post_send(rp.fold_peer, kFoldTag, bytes_of(host_c(0), n * bpp));
      if (z) tx->post_send(rp.fold_peer, kFoldTag + 1, bytes_of(host_z(0), n * sizeof(float)));
      tx->wait_all();
    } else {
      sync();
    }
  } else if (rp.fold == RankPlan::Fold::receive && n > 0) {
    BlendSource src;
    if (mapped(rp.fold_peer)) {
      tx->await(rp.fold_peer, base);
      src = {peer_color(rp.fold_peer), z ? peer_depth(rp.fold_peer) : nullptr};
      tx->count_bytes(n * px_bytes());
      if (cfg.copy_then_blend) {
        std::byte* s = dev_slot[0].get();
        NUMACOMP_CUDA_CHECK(
            cudaMemcpyAsync(s, src.color, n * bpp, cudaMemcpyDeviceToDevice, stream));
        if (z)
          NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(slot_z(s), src.depth, n * sizeof(float),
                                              cudaMemcpyDeviceToDevice, stream));
        src = {s, z ? slot_z(s) : nullptr};
      }
    } else {
      std::byte* h = host_slot[0].get();
      const auto rc = tx->post_recv(rp.fold_peer, kFoldTag, bytes_of(h, n * bpp));
      if (z)
        tx->wait(tx->post_recv(rp.fold_peer, kFoldTag + 1, bytes_of(slot_z(h), n * sizeof(float))));
      tx->wait(rc);
      copy_host_to_slot(h, dev_slot[0].get(), n);
      src = {dev_slot[0].get(), z ? slot_z(dev_slot[0].get()) : nullptr};
    }
    // The receiver is in front of its fold partner.
    cuda_blend_sources(opts.precision, opts.mode, nullptr, 0, &src, 1, work, z ? work_z() : nullptr,
                       pixels, stream);
    sync();
    tx->wait_all();
  } else {
    sync();
  }
  tx->publish(base);  // stage 0: this rank's buffer holds its round-0 input
}

void DeviceEngine::Impl::run_round(int r, std::uint64_t base) {
  const Round& rd = me().rounds[static_cast<std::size_t>(r)];
  const Range mine = rd.pieces[static_cast<std::size_t>(rd.position)];
  const std::size_t kept = static_cast<std::size_t>(mine.size());
  const int k = static_cast<int>(rd.group.size());
  auto slot = [&](int m) { return static_cast<std::size_t>(m < rd.position ? m : m - 1); };

  // Staged members: receive their piece of our range; send them their piece of ours (from host
  // memory, so the copy out of the device is done before any send is posted).
  std::vector<Transport::Request> rc(static_cast<std::size_t>(k), -1),
      rz(static_cast<std::size_t>(k), -1);
  bool sends = false;
  for (int m = 0; m < k; ++m) {
    const int peer = rd.group[static_cast<std::size_t>(m)];
    if (m == rd.position || mapped(peer)) continue;
    if (kept > 0) {
      std::byte* h = host_slot[slot(m)].get();
      rc[static_cast<std::size_t>(m)] = tx->post_recv(peer, 2 * r, bytes_of(h, kept * bpp));
      if (z)
        rz[static_cast<std::size_t>(m)] =
            tx->post_recv(peer, 2 * r + 1, bytes_of(slot_z(h), kept * sizeof(float)));
    }
    const Range pc = rd.pieces[static_cast<std::size_t>(m)];
    if (pc.empty()) continue;
    const std::size_t len = static_cast<std::size_t>(pc.size()),
                      off = static_cast<std::size_t>(pc.begin);
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_c(pc.begin), work + off * bpp, len * bpp,
                                        cudaMemcpyDeviceToHost, stream));
    if (z)
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_z(pc.begin), work_z() + off, len * sizeof(float),
                                          cudaMemcpyDeviceToHost, stream));
    sends = true;
  }
  if (sends) {
    sync();
    for (int m = 0; m < k; ++m) {
      const int peer = rd.group[static_cast<std::size_t>(m)];
      const Range pc = rd.pieces[static_cast<std::size_t>(m)];
      if (m == rd.position || mapped(peer) || pc.empty()) continue;
      const std::size_t len = static_cast<std::size_t>(pc.size());
      tx->post_send(peer, 2 * r, bytes_of(host_c(pc.begin), len * bpp));
      if (z) tx->post_send(peer, 2 * r + 1, bytes_of(host_z(pc.begin), len * sizeof(float)));
    }
  }

  if (kept > 0) {
    // The sources in the CPU engine's order: front members nearest first, then back members
    // nearest first. A mapped member is read in place once it has finished the previous round.
    auto source = [&](int m) -> BlendSource {
      const int peer = rd.group[static_cast<std::size_t>(m)];
      if (mapped(peer)) {
        tx->await(peer, base + static_cast<std::uint64_t>(r));
        tx->count_bytes(kept * px_bytes());
        BlendSource s{peer_color(peer) + static_cast<std::size_t>(mine.begin) * bpp,
                      z ? peer_depth(peer) + mine.begin : nullptr};
        if (!cfg.copy_then_blend) return s;
        std::byte* d = dev_slot[slot(m)].get();
        NUMACOMP_CUDA_CHECK(
            cudaMemcpyAsync(d, s.color, kept * bpp, cudaMemcpyDeviceToDevice, stream));
        if (z)
          NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(slot_z(d), s.depth, kept * sizeof(float),
                                              cudaMemcpyDeviceToDevice, stream));
        return {d, z ? slot_z(d) : nullptr};
      }
      tx->wait(rc[static_cast<std::size_t>(m)]);
      if (z) tx->wait(rz[static_cast<std::size_t>(m)]);
      std::byte* d = dev_slot[slot(m)].get();
      copy_host_to_slot(host_slot[slot(m)].get(), d, kept);
      return {d, z ? slot_z(d) : nullptr};
    };
    std::vector<BlendSource> front, back;
    for (int m = rd.position - 1; m >= 0; --m) front.push_back(source(m));
    for (int m = rd.position + 1; m < k; ++m) back.push_back(source(m));
    cuda_blend_sources(opts.precision, opts.mode, front.data(), static_cast<int>(front.size()),
                       back.data(), static_cast<int>(back.size()),
                       work + static_cast<std::size_t>(mine.begin) * bpp,
                       z ? work_z() + mine.begin : nullptr, mine.size(), stream);
  }
  sync();
  tx->wait_all();
  tx->publish(base + static_cast<std::uint64_t>(r) + 1);  // stage r+1: round r is in our buffer
}

// Writes range x of an image laid out like the working image (colour at src_c, depth at src_z,
// device memory) into the output, converting the colour format if needed.
void DeviceEngine::Impl::emit(Range x, const std::byte* src_c, const float* src_z, bool with_depth,
                              const ImageView& output) {
  if (x.empty()) return;
  const ColorFormat of = output.desc().color;
  const std::size_t obpp = bytes_per_pixel(of), len = static_cast<std::size_t>(x.size()),
                    off = static_cast<std::size_t>(x.begin);
  const std::byte* s = src_c + off * bpp;
  std::byte* d = output.color() ? output.color() + off * obpp : nullptr;
  if (depth_only) {
    // No colour travels; the output's colour, if it has a buffer, is written empty (zero bytes).
    if (d && memory_space(d) == MemorySpace::device) {
      NUMACOMP_CUDA_CHECK(cudaMemsetAsync(d, 0, len * obpp, stream));
    } else if (d) {
      sync();
      std::memset(d, 0, len * obpp);
    }
  } else if (of == opts.precision) {
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(d, s, len * bpp, cudaMemcpyDefault, stream));
  } else if (memory_space(output.color()) == MemorySpace::device) {
    cuda_convert_color(opts.precision, s, of, d, x.size(), stream);
  } else {
    if (!out_stage.get() || out_stage_format != of) {
      sync();
      out_stage = DeviceMem(static_cast<std::size_t>(pixels) * obpp);
      out_stage_format = of;
    }
    std::byte* st = out_stage.get() + off * obpp;
    cuda_convert_color(opts.precision, s, of, st, x.size(), stream);
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(d, st, len * obpp, cudaMemcpyDeviceToHost, stream));
  }
  if (with_depth)
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(output.depth() + off, src_z + off, len * sizeof(float),
                                        cudaMemcpyDefault, stream));
}

void DeviceEngine::Impl::gather(const ImageView& output, std::uint64_t base) {
  // Whether the root wants depth back is known only to the root.
  int root_info = 0;
  if (rank == opts.root) root_info = output.desc().depth && z;
  MPI_Bcast(&root_info, 1, MPI_INT, opts.root, comm);
  const bool with_depth = root_info != 0;
  const std::uint64_t final_stage = base + static_cast<std::uint64_t>(plan.rounds());

  if (rank != opts.root) {
    const Range x = me().result;
    if (x.empty() || mapped(opts.root)) return;  // a mapped root reads our result itself
    const std::size_t len = static_cast<std::size_t>(x.size()),
                      off = static_cast<std::size_t>(x.begin);
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_c(x.begin), work + off * bpp, len * bpp,
                                        cudaMemcpyDeviceToHost, stream));
    if (with_depth)
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_z(x.begin), work_z() + off, len * sizeof(float),
                                          cudaMemcpyDeviceToHost, stream));
    sync();
    tx->post_send(opts.root, kGatherTag, bytes_of(host_c(x.begin), len * bpp));
    if (with_depth)
      tx->post_send(opts.root, kGatherTag + 1, bytes_of(host_z(x.begin), len * sizeof(float)));
    tx->wait_all();
    return;
  }

  // Every mapped rank must have finished its last round before the root reads its result, and
  // before the root writes staged results into its own buffer (which those ranks read in their
  // rounds).
  for (int r : plan.virtual_ranks)
    if (r != rank && mapped(r)) tx->await(r, final_stage);
  bool staged = false;
  for (int r : plan.virtual_ranks) {
    const Range x = plan.rank[static_cast<std::size_t>(r)].result;
    if (r == rank || mapped(r) || x.empty()) continue;
    const std::size_t len = static_cast<std::size_t>(x.size());
    tx->post_recv(r, kGatherTag, bytes_of(host_c(x.begin), len * bpp));
    if (with_depth)
      tx->post_recv(r, kGatherTag + 1, bytes_of(host_z(x.begin), len * sizeof(float)));
    staged = true;
  }
  emit(me().result, work, z ? work_z() : nullptr, with_depth, output);
  for (int r : plan.virtual_ranks) {
    const Range x = plan.rank[static_cast<std::size_t>(r)].result;
    if (r == rank || !mapped(r) || x.empty()) continue;
    emit(x, peer_color(r), z ? peer_depth(r) : nullptr, with_depth, output);
    tx->count_bytes(static_cast<std::uint64_t>(x.size()) *
                    (bpp + (with_depth ? sizeof(float) : 0)));
  }
  if (staged) {
    tx->wait_all();
    for (int r : plan.virtual_ranks) {
      const Range x = plan.rank[static_cast<std::size_t>(r)].result;
      if (r == rank || mapped(r) || x.empty()) continue;
      // Through this rank's own buffer (no longer read by anyone), so emit converts on the device.
      const std::size_t len = static_cast<std::size_t>(x.size()),
                        off = static_cast<std::size_t>(x.begin);
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(work + off * bpp, host_c(x.begin), len * bpp,
                                          cudaMemcpyHostToDevice, stream));
      if (with_depth)
        NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(work_z() + off, host_z(x.begin), len * sizeof(float),
                                            cudaMemcpyHostToDevice, stream));
      emit(x, work, z ? work_z() : nullptr, with_depth, output);
    }
  }
  if (output.desc().depth && !with_depth) {
    if (memory_space(output.depth()) == MemorySpace::device) {
      cuda_fill_depth(output.depth(), kEmptyDepth, pixels, stream);
    } else {
      sync();
      std::fill_n(output.depth(), pixels, kEmptyDepth);
    }
  }
  sync();
}

void DeviceEngine::Impl::write_owned(const ImageView& output) {
  const Range x = me().result;
  if (x.empty()) return;
  const bool with_depth = z && output.desc().depth;
  emit(x, work, z ? work_z() : nullptr, with_depth, output);
  if (output.desc().depth && !with_depth) {
    if (memory_space(output.depth()) == MemorySpace::device) {
      cuda_fill_depth(output.depth() + x.begin, kEmptyDepth, x.size(), stream);
    } else {
      sync();
      std::fill(output.depth() + x.begin, output.depth() + x.end, kEmptyDepth);
    }
  }
  sync();
}

FrameStats DeviceEngine::composite(const ConstImageView& input, const ImageView& output) {
  Impl& m = *impl_;
  agree(m.comm, [&] { m.validate_frame(input, output); });
  // Progress stages of this frame: base + s for s = 0 (loaded and folded) .. rounds (finished).
  // Later frames use larger values, so a counter never has to be reset.
  const std::uint64_t base = m.frame * static_cast<std::uint64_t>(m.plan.rounds() + 1) + 1;
  ++m.frame;
  FrameStats st;
  const std::uint64_t sent0 = m.tx->bytes_sent();
  std::string err;
  const double t0 = now_ms();
  double t1 = t0;
  try {
    if (m.pixels > 0) {
      m.load_input(input);
      m.run_fold(base);
      if (m.me().fold != RankPlan::Fold::send)
        for (int r = 0; r < m.plan.rounds(); ++r) m.run_round(r, base);
    }
    t1 = now_ms();
    if (m.pixels > 0) {
      if (m.opts.gather)
        m.gather(output, base);
      else
        m.write_owned(output);
    }
  } catch (const PeerFailed&) {
    m.tx->fail();  // a peer's own error is the one to report; release our waiters too
  } catch (const std::exception& e) {
    err = e.what();
    m.tx->fail();  // peers waiting for this rank stop now, not at their timeout
  }
  // The frame barrier (no rank overwrites its buffer while a peer may still read it) doubles as the
  // error agreement: a CUDA error on one rank reaches all of them here. After a failed frame every
  // rank's counter is set to this frame's last stage before any rank starts the next frame.
  try {
    agree_on_error(m.comm, err);
  } catch (...) {
    m.tx->publish(base + static_cast<std::uint64_t>(m.plan.rounds()));
    MPI_Barrier(m.comm);
    throw;
  }
  st.composite_ms = t1 - t0;
  st.gather_ms = now_ms() - t1;
  st.bytes_sent = m.tx->bytes_sent() - sent0;
  return st;
}

const Plan& DeviceEngine::plan() const {
  return impl_->plan;
}
const CompositeOptions& DeviceEngine::options() const {
  return impl_->opts;
}
ImageDesc DeviceEngine::working_desc() const {
  return ImageDesc{impl_->width, impl_->height, impl_->opts.precision, impl_->z};
}
Range DeviceEngine::owned() const {
  return impl_->me().result;
}
std::string DeviceEngine::describe_paths() const {
  return impl_->tx->describe_all();
}

}  // namespace numacomp
