// The device pixel backend: the working image lies in device memory that the CUDA IPC transport
// exposes to the ranks of its host, so a round blends the pieces of mapped members straight out of
// their device memory into this rank's piece in one fused kernel (P2P read-and-blend), and the
// pieces of message members through pinned host memory (MPI never sees a device pointer). Every
// operation is asynchronous on the backend's stream; flush() waits for it. The kernels round the
// same operations the same way as the host's (collectives/cuda/blend_kernels.hpp), so results are
// the host backend's bit for bit.
#include <cuda_runtime_api.h>

#include <algorithm>
#include <cstring>
#include <utility>
#include <vector>

#include "collectives/backend.hpp"
#include "collectives/compositor.hpp"
#include "collectives/cuda/blend_kernels.hpp"
#include "collectives/cuda/device.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"

namespace numacomp {

namespace {

std::size_t align_up(std::size_t n, std::size_t a) {
  return (n + a - 1) / a * a;
}

// Owning device and pinned host allocations; empty until allocated, freed on destruction.
template <bool kPinned>
class Mem {
 public:
  Mem() = default;
  explicit Mem(std::size_t bytes) {
    if (!bytes) return;
    if constexpr (kPinned)
      NUMACOMP_CUDA_CHECK(cudaMallocHost(&p_, bytes));
    else
      NUMACOMP_CUDA_CHECK(cudaMalloc(&p_, bytes));
  }
  ~Mem() {
    if (!p_) return;
    if constexpr (kPinned)
      cudaFreeHost(p_);
    else
      cudaFree(p_);
  }
  Mem(Mem&& o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
  Mem& operator=(Mem&& o) noexcept {
    std::swap(p_, o.p_);
    return *this;
  }
  std::byte* get() const { return static_cast<std::byte*>(p_); }

 private:
  void* p_ = nullptr;
};
using DeviceMem = Mem<false>;
using PinnedMem = Mem<true>;

class DeviceBackend final : public PixelBackend {
 public:
  DeviceBackend(const CompositeOptions& o, std::int64_t width, std::int64_t height)
      : mode_(o.mode),
        precision_(o.precision),
        width_(width),
        height_(height),
        pixels_(width * height),
        z_(o.mode != Mode::over),
        depth_only_(o.mode == Mode::depth),
        bpp_(depth_only_ ? 0 : bytes_per_pixel(o.precision)),
        check_finite_(o.mode != Mode::depth) {
    // A blocking stream: the engine's work is ordered after the caller's work on the legacy
    // default stream (a render kernel, a cudaMemcpy), as a cudaMemcpy would be.
    NUMACOMP_CUDA_CHECK(cudaStreamCreateWithFlags(&stream_, cudaStreamDefault));
    // One count per rank: the root of a one pass checks every rank's colour.
    NUMACOMP_CUDA_CHECK(
        cudaMallocHost(reinterpret_cast<void**>(&flag_host_), kMaxPassRanks * sizeof(int)));
    flag_ = DeviceMem(kMaxPassRanks * sizeof(int));
    NUMACOMP_CUDA_CHECK(cudaEventCreateWithFlags(&caller_done_, cudaEventDisableTiming));
  }
  ~DeviceBackend() override {
    // Work still queued after a failed frame (copies out of mapped peers) ends before the stream
    // and the staging buffers go; its errors do not matter any more.
    if (stream_ && cudaStreamSynchronize(stream_) != cudaSuccess) cudaGetLastError();
    if (caller_done_) cudaEventDestroy(caller_done_);
    if (stream_) cudaStreamDestroy(stream_);
    if (flag_host_) cudaFreeHost(flag_host_);
  }

  void attach(std::byte* exposed, const ExposedLayout& layout) override {
    work_ = layout.planes(exposed);
    // A lent framebuffer's tiles start as all possibly active, until a renderer flags them.
    if (work_.tiles) {
      NUMACOMP_CUDA_CHECK(cudaMemset(work_.tiles, 1, tile_count()));
      NUMACOMP_CUDA_CHECK(cudaDeviceSynchronize());
    }
  }
  void reserve(std::size_t slots, std::size_t bytes, bool whole_image) override {
    for (std::size_t i = 0; i < slots; ++i) {
      host_slot_.emplace_back(bytes);
      dev_slot_.emplace_back(bytes + 256);  // colour, then depth on a 256-byte boundary
    }
    if (whole_image) host_image_ = PinnedMem(static_cast<std::size_t>(pixels_) * px_bytes());
    front_.reserve(16);
    back_.reserve(16);
    pass_sources_.reserve(kMaxPassRanks);
    pass_tiles_.reserve(kMaxPassRanks);
  }
  std::byte* slot(std::size_t i) override { return host_slot_[i].get(); }

  void check_frame(const ConstImageView& input, const ImageView& output,
                   bool wants_output) const override {
    const ImageDesc& in = input.desc();
    if (!depth_only_ && in.pixels() > 0 && memory_space(input.color()) != MemorySpace::device)
      throw Error(
          "the input colour is not in device memory (upload it first, e.g. with DeviceImage, or "
          "composite on the CPU)");
    if (z_ && in.pixels() > 0 && memory_space(input.depth()) != MemorySpace::device)
      throw Error("the input depth is not in device memory");
    // The gather decides from one plane where the output lives (host outputs receive messages).
    if (wants_output && output.color() && output.depth() &&
        memory_space(output.color()) != memory_space(output.depth()))
      throw Error(
          "the output's colour and depth planes lie in different memories (one on the GPU, one "
          "on the host): put both on the same side");
  }

  std::int64_t load(const ConstImageView& input, const Rect&, Range, std::optional<Range>,
                    bool) override {
    rounds_frame_ = true;
    const ColorFormat from = input.desc().color;
    if (!depth_only_ && pixels_ > 0) {
      // Non-finite colour is an error, as on the host; only float formats can hold it.
      // (In a lent framebuffer's tiles flagged empty nothing is read, so nothing is checked.)
      if (check_finite_ && from != ColorFormat::rgba8)
        count_nonfinite(from, input.color(), lent(input) ? work_.tiles : nullptr);
      // A lent framebuffer (the input is the working image) in the working format stays where
      // it is: compositing starts without copying it.
      if (!lent(input) || from != precision_)
        cuda_convert_color(from, input.color(), precision_, work_.color, pixels_, stream_);
    }
    // NaN depth means "no fragment": map it to +infinity so the depth test never sees NaN (in
    // place for a lent framebuffer). Pixels are then canonical as the CPU load leaves them, so
    // the results stay the CPU Compositor's byte for byte for any input: in z mode the same pass
    // zeroes the colour where there is no fragment, in over mode no channel stays -0.
    if (z_ && pixels_ > 0)
      cuda_copy_depth(input.depth(), work_.depth, pixels_, stream_,
                      depth_only_ ? nullptr : work_.color, precision_);
    if (mode_ == Mode::over && pixels_ > 0)
      cuda_clear_negative_zeros(precision_, work_.color, pixels_, stream_);
    // The rounds skip a source's tiles flagged empty and read the others whole: a lent
    // framebuffer's tiles flagged empty are made empty first, so they composite as the one pass
    // takes them; an input of the caller's own has its tiles found once it is canonical.
    if (work_.tiles && lent(input))
      cuda_clear_empty_tiles(precision_, depth_only_ ? nullptr : work_.color, work_.depth, width_,
                             height_, work_.tiles, stream_);
    else if (work_.tiles && pixels_ > 0)
      cuda_find_tiles(precision_, mode_, depth_only_ ? nullptr : work_.color, work_.depth, width_,
                      height_, work_.tiles, nullptr, nullptr, stream_);
    if (check_finite_ && !depth_only_ && from != ColorFormat::rgba8 && pixels_ > 0) {
      flush();
      throw_if_nonfinite();
    }
    NUMACOMP_CUDA_CHECK(cudaEventRecord(caller_done_, stream_));
    return 0;  // active pixels are not counted on the device
  }

  int one_pass_ranks() const override { return kMaxPassRanks; }
  Planes stage_for_pass(const ConstImageView& input, bool in_place) override {
    rounds_frame_ = false;
    const ColorFormat from = input.desc().color;
    Planes p{};
    bool enqueued = false;
    if (!depth_only_ && pixels_ > 0) {
      // A float input converted to another format is checked here, where its own values are;
      // colour the pass reads as it is (and converted colour in a float working format) is
      // checked by the root, for every rank in one context (run_pass).
      if (check_finite_ && from != ColorFormat::rgba8 && from != precision_) {
        count_nonfinite(from, input.color());
        flush();
        throw_if_nonfinite();
      }
      p.color = const_cast<std::byte*>(input.color());
    }
    if (z_ && pixels_ > 0) p.depth = const_cast<float*>(input.depth());
    const bool is_lent = lent(input);
    if (work_.tiles && is_lent) {
      p.tiles = work_.tiles;  // as the renderer flagged them
    } else if (work_.tiles && !in_place && pixels_ > 0) {
      // Copied with its tiles found in the same pass (colour converted first where it must be).
      const bool convert = !depth_only_ && from != precision_;
      if (convert)
        cuda_convert_color(from, input.color(), precision_, work_.color, pixels_, stream_);
      cuda_find_tiles(precision_, mode_, depth_only_ ? nullptr : (convert ? work_.color : p.color),
                      p.depth, width_, height_, work_.tiles,
                      depth_only_ || convert ? nullptr : work_.color, z_ ? work_.depth : nullptr,
                      stream_);
      if (!depth_only_) p.color = work_.color;
      if (z_) p.depth = work_.depth;
      p.tiles = work_.tiles;
      enqueued = true;
    } else {
      if (!depth_only_ && pixels_ > 0 &&
          (from != precision_ || (!in_place && input.color() != work_.color))) {
        cuda_convert_color(from, input.color(), precision_, work_.color, pixels_, stream_);
        p.color = work_.color;
        enqueued = true;
      }
      if (z_ && pixels_ > 0 && !in_place && input.depth() != work_.depth) {
        NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(work_.depth, input.depth(),
                                            static_cast<std::size_t>(pixels_) * sizeof(float),
                                            cudaMemcpyDeviceToDevice, stream_));
        p.depth = work_.depth;
        enqueued = true;
      }
    }
    // A copy on the stream follows the caller's work on the legacy default stream, and the flush
    // before the publish waits for it. Where nothing was enqueued (a lent framebuffer) the root
    // still reads what the caller drew: wait for the legacy stream from the host, which puts no
    // work of this rank on the shared GPU. The root's own pass is ordered after its caller's work.
    if (!in_place && !enqueued) NUMACOMP_CUDA_CHECK(cudaStreamSynchronize(cudaStreamLegacy));
    return p;
  }
  void run_pass(const PlanProgram& program, const std::vector<Planes>& sources,
                const ImageView& out) override {
    pass_sources_.clear();
    for (const Planes& p : sources) pass_sources_.push_back(BlendSource{p.color, p.depth});
    const int ranks = static_cast<int>(pass_sources_.size());
    if (check_finite_ && !depth_only_ && precision_ != ColorFormat::rgba8 && pixels_ > 0) {
      // Every rank's colour checked before the output is written: one error for every rank.
      int* counts = reinterpret_cast<int*>(flag_.get());
      for (int r = 0; r < ranks; ++r)
        cuda_count_nonfinite(precision_, pass_sources_[static_cast<std::size_t>(r)].color, pixels_,
                             counts + r, stream_, sources[static_cast<std::size_t>(r)].tiles,
                             width_);
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(flag_host_, counts,
                                          static_cast<std::size_t>(ranks) * sizeof(int),
                                          cudaMemcpyDeviceToHost, stream_));
      flush();
      for (int r = 0; r < ranks; ++r)
        if (flag_host_[r] != 0)
          throw Error("the input of rank " + std::to_string(r) + " has " +
                      std::to_string(flag_host_[r]) +
                      " pixel(s) with NaN or infinite colour (sanitise the input before the "
                      "upload, or fix the renderer)");
    }
    pass_tiles_.clear();
    bool tiled = false;
    for (const Planes& p : sources) {
      pass_tiles_.push_back(p.tiles);
      tiled = tiled || p.tiles != nullptr;
    }
    cuda_plan_pass(precision_, mode_, program, pass_sources_.data(),
                   depth_only_ ? nullptr : out.color(), out.depth(), pixels_, stream_,
                   tiled ? pass_tiles_.data() : nullptr, width_);
    if (depth_only_ && out.color())
      NUMACOMP_CUDA_CHECK(cudaMemsetAsync(
          out.color(), 0, static_cast<std::size_t>(pixels_) * bytes_per_pixel(out.desc().color),
          stream_));
  }

  // Dense pieces in the working format are the working planes themselves.
  PieceHeader encode(const WireFormat&, Range x, Encoding, bool) override {
    return PieceHeader::dense_of(x.size());
  }
  PieceView outgoing(const WireFormat& w, const PieceHeader& h, Range x) override {
    const std::size_t len = static_cast<std::size_t>(x.size()),
                      off = static_cast<std::size_t>(x.begin);
    PieceView v{h};
    if (bpp_) {
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_c(x.begin), work_.color + off * bpp_, len * bpp_,
                                          cudaMemcpyDeviceToHost, stream_));
      v.color = host_c(x.begin);
    }
    if (w.has_depth) {
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(host_z(x.begin), work_.depth + off, len * sizeof(float),
                                          cudaMemcpyDeviceToHost, stream_));
      v.depth = reinterpret_cast<const std::byte*>(host_z(x.begin));
    }
    return v;
  }
  PieceView landing(const WireFormat& w, const PieceHeader& h, Range x) override {
    PieceView v{h};
    if (bpp_) v.color = host_c(x.begin);
    if (w.has_depth) v.depth = reinterpret_cast<const std::byte*>(host_z(x.begin));
    return v;
  }
  PieceView received(const WireFormat& w, const PieceView& v, Range x, int slot) override {
    const std::size_t len = static_cast<std::size_t>(x.size());
    std::byte* c = nullptr;
    float* d = nullptr;
    if (slot < 0) {  // a result landed in host staging: into this rank's own working planes
      if (bpp_) c = work_.color + static_cast<std::size_t>(x.begin) * bpp_;
      if (w.has_depth) d = work_.depth + x.begin;
    } else {
      std::byte* s = dev_slot_[static_cast<std::size_t>(slot)].get();
      c = s;
      d = reinterpret_cast<float*>(s + align_up(len * bpp_, 256));
    }
    PieceView out{v.h};
    if (bpp_ && v.color) {
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(c, v.color, len * bpp_, cudaMemcpyHostToDevice, stream_));
      out.color = c;
    }
    if (w.has_depth && v.depth) {
      NUMACOMP_CUDA_CHECK(
          cudaMemcpyAsync(d, v.depth, len * sizeof(float), cudaMemcpyHostToDevice, stream_));
      out.depth = reinterpret_cast<const std::byte*>(d);
    }
    return out;
  }

  void blend_begin(Range mine, int, std::optional<Range>) override {
    mine_ = mine;
    front_.clear();
    back_.clear();
  }
  void blend_add(const WireFormat&, const PieceView& v, bool front) override {
    const BlendSource s{v.color, reinterpret_cast<const float*>(v.depth), v.tiles};
    (front ? front_ : back_).push_back(s);
  }
  std::int64_t blend_end() override {
    if (mine_.empty() || (front_.empty() && back_.empty())) return 0;
    const std::size_t at = static_cast<std::size_t>(mine_.begin);
    // With tiles, sources' empty tiles are not read and this rank's flags rise where the blend
    // may write a fragment, so the next round's reader of a piece and the gather skip its tiles
    // that are still empty.
    const TileSpan span{work_.tiles, mine_.begin, width_};
    cuda_blend_sources(precision_, mode_, front_.data(), static_cast<int>(front_.size()),
                       back_.data(), static_cast<int>(back_.size()),
                       bpp_ ? work_.color + at * bpp_ : nullptr,
                       z_ ? work_.depth + mine_.begin : nullptr, mine_.size(), stream_,
                       work_.tiles ? &span : nullptr);
    return mine_.size() * static_cast<std::int64_t>(front_.size() + back_.size());
  }

  void decode(const WireFormat& w, const PieceView& v, Range x, const ImageView& out,
              bool with_depth) override;
  std::int64_t decode_own(const WireFormat& w, Range x, const ImageView& out,
                          bool with_depth) override {
    const PieceHeader h = encode(w, x, Encoding::dense, false);
    PieceView v = piece_at(w, h, work_, x, nullptr);
    // After a one pass the working planes hold its result, which the flags (this rank's input's)
    // do not describe.
    if (!rounds_frame_) v.tiles = nullptr;
    decode(w, v, x, out, with_depth);
    return x.size();
  }
  void clear_depth(const ImageView& out) override {
    if (memory_space(out.depth()) == MemorySpace::device) {
      cuda_fill_depth(out.depth(), kEmptyDepth, out.desc().pixels(), stream_);
    } else {
      flush();
      std::fill_n(out.depth(), out.desc().pixels(), kEmptyDepth);
    }
  }
  void flush() override { NUMACOMP_CUDA_CHECK(cudaStreamSynchronize(stream_)); }
  void drain() noexcept override {
    if (cudaStreamSynchronize(stream_) != cudaSuccess) cudaGetLastError();
  }

 private:
  std::size_t px_bytes() const { return bpp_ + (z_ ? sizeof(float) : 0); }
  std::size_t tile_count() const {
    return static_cast<std::size_t>(TileMask::count_for(width_, height_));
  }
  // Whether the input is the lent framebuffer (the working planes themselves).
  bool lent(const ConstImageView& input) const {
    return depth_only_ ? input.depth() == work_.depth
                       : input.color() == reinterpret_cast<const std::byte*>(work_.color);
  }
  // The input's pixels with a NaN or infinite channel (with tiles, in those not flagged empty),
  // counted on the stream into flag_host_[0]; throw_if_nonfinite reads the count after a flush.
  void count_nonfinite(ColorFormat from, const std::byte* color,
                       const std::uint8_t* tiles = nullptr) {
    cuda_count_nonfinite(from, color, pixels_, reinterpret_cast<int*>(flag_.get()), stream_, tiles,
                         width_);
    NUMACOMP_CUDA_CHECK(
        cudaMemcpyAsync(flag_host_, flag_.get(), sizeof(int), cudaMemcpyDeviceToHost, stream_));
  }
  void throw_if_nonfinite() const {
    if (*flag_host_ != 0)
      throw Error(std::to_string(*flag_host_) + " input pixel(s) have NaN or infinite colour " +
                  "(sanitise the input before the upload, or fix the renderer)");
  }
  std::byte* host_c(std::int64_t at) const {
    return host_image_.get() + static_cast<std::size_t>(at) * bpp_;
  }
  float* host_z(std::int64_t at) const {
    return reinterpret_cast<float*>(host_image_.get() + static_cast<std::size_t>(pixels_) * bpp_) +
           at;
  }

  Mode mode_;
  ColorFormat precision_;
  std::int64_t width_, height_, pixels_;
  bool z_, depth_only_;
  std::size_t bpp_;
  bool check_finite_;
  cudaStream_t stream_ = nullptr;
  // Recorded on the stream after a load: the stream then waits for the caller's work on the legacy
  // default stream (a render kernel drawing the input) even when the load enqueued nothing else,
  // so a flush before a publish also covers what peers are about to read in place.
  cudaEvent_t caller_done_ = nullptr;
  Planes work_;                       // device memory
  std::vector<PinnedMem> host_slot_;  // per group member: its piece received over MPI
  std::vector<DeviceMem> dev_slot_;   // per group member: that piece on this device
  PinnedMem host_image_;              // a full working image in host memory: sends, gather
  DeviceMem out_stage_;  // full-size image of the output format, for converting to host outputs
  ColorFormat out_stage_format_ = ColorFormat::rgba8;
  DeviceMem flag_;  // non-finite count of the input
  int* flag_host_ = nullptr;
  Range mine_;
  bool rounds_frame_ = true;  // this frame loaded its input for the rounds (not a one pass)
  std::vector<BlendSource> front_, back_;
  std::vector<BlendSource> pass_sources_;        // by rank
  std::vector<const std::uint8_t*> pass_tiles_;  // by rank: TileMask flags, or null
};

// Writes piece v (dense, working format, covering range x of the image) into the output,
// converting the colour format if needed; the output may be in device or host memory.
void DeviceBackend::decode(const WireFormat& w, const PieceView& v, Range x, const ImageView& out,
                           bool with_depth) {
  if (x.empty()) return;
  const ColorFormat of = out.desc().color;
  const std::size_t obpp = bytes_per_pixel(of), len = static_cast<std::size_t>(x.size()),
                    off = static_cast<std::size_t>(x.begin);
  std::byte* d = out.color() ? out.color() + off * obpp : nullptr;
  // A piece with tiles (a mapped peer's result, or this rank's own) into device planes of the
  // working format: its empty tiles are written empty, not read.
  const bool copy_depth = out.depth() && with_depth && w.has_depth;
  if (v.tiles && d && !depth_only_ && of == precision_ && memory_space(d) == MemorySpace::device &&
      (!out.depth() || (copy_depth && memory_space(out.depth()) == MemorySpace::device))) {
    cuda_copy_tiles(v.color, copy_depth ? reinterpret_cast<const float*>(v.depth) : nullptr, bpp_,
                    v.tiles, x.begin, width_, d, copy_depth ? out.depth() + off : nullptr, x.size(),
                    stream_);
    return;
  }
  if (depth_only_) {
    // No colour travels; the output's colour, if it has a buffer, is written empty (zero bytes).
    if (d && memory_space(d) == MemorySpace::device) {
      NUMACOMP_CUDA_CHECK(cudaMemsetAsync(d, 0, len * obpp, stream_));
    } else if (d) {
      flush();
      std::memset(d, 0, len * obpp);
    }
  } else if (of == precision_) {
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(d, v.color, len * bpp_, cudaMemcpyDefault, stream_));
  } else if (memory_space(out.color()) == MemorySpace::device) {
    cuda_convert_color(precision_, v.color, of, d, x.size(), stream_);
  } else {
    if (!out_stage_.get() || out_stage_format_ != of) {
      flush();
      out_stage_ = DeviceMem(static_cast<std::size_t>(pixels_) * obpp);
      out_stage_format_ = of;
    }
    std::byte* st = out_stage_.get() + off * obpp;
    cuda_convert_color(precision_, v.color, of, st, x.size(), stream_);
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(d, st, len * obpp, cudaMemcpyDeviceToHost, stream_));
  }
  if (!out.depth()) return;
  if (with_depth && w.has_depth) {
    NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(out.depth() + off, v.depth, len * sizeof(float),
                                        cudaMemcpyDefault, stream_));
  } else if (memory_space(out.depth()) == MemorySpace::device) {
    cuda_fill_depth(out.depth() + off, kEmptyDepth, x.size(), stream_);
  } else {
    flush();
    std::fill(out.depth() + x.begin, out.depth() + x.end, kEmptyDepth);
  }
}

}  // namespace

std::unique_ptr<PixelBackend> make_device_backend(const CompositeOptions& o, const WireFormat& wire,
                                                  std::int64_t width, std::int64_t height) {
  (void)wire;  // dense pieces in the working format: the wire format is the working image's
  return std::make_unique<DeviceBackend>(o, width, height);
}

}  // namespace numacomp
