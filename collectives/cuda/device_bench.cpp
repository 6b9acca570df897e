#include "collectives/cuda/device_bench.hpp"

#include <cuda_runtime_api.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <set>
#include <sstream>

#include "collectives/compositor.hpp"
#include "collectives/cuda/bench_kernels.hpp"
#include "collectives/cuda/blend_kernels.hpp"
#include "collectives/cuda/device.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"

namespace numacomp {

namespace {

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double max_over(MPI_Comm comm, double v) {
  MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_DOUBLE, MPI_MAX, comm);
  return v;
}

// Device-to-device copy bandwidth of the current GPU, bytes read plus bytes written per second
// (the ceiling is measured once on the card rather than taken from the datasheet).
double measure_copy_gbs() {
  const std::size_t bytes = std::size_t{512} << 20;
  void *a = nullptr, *b = nullptr;
  cudaEvent_t e0 = nullptr, e1 = nullptr;
  double gbs = 0;
  try {
    NUMACOMP_CUDA_CHECK(cudaMalloc(&a, bytes));
    NUMACOMP_CUDA_CHECK(cudaMalloc(&b, bytes));
    NUMACOMP_CUDA_CHECK(cudaMemset(a, 1, bytes));
    NUMACOMP_CUDA_CHECK(cudaEventCreate(&e0));
    NUMACOMP_CUDA_CHECK(cudaEventCreate(&e1));
    for (int i = 0; i < 3; ++i)
      NUMACOMP_CUDA_CHECK(cudaMemcpy(b, a, bytes, cudaMemcpyDeviceToDevice));
    std::vector<double> ms;
    for (int i = 0; i < 10; ++i) {
      NUMACOMP_CUDA_CHECK(cudaEventRecord(e0));
      NUMACOMP_CUDA_CHECK(cudaMemcpyAsync(b, a, bytes, cudaMemcpyDeviceToDevice));
      NUMACOMP_CUDA_CHECK(cudaEventRecord(e1));
      NUMACOMP_CUDA_CHECK(cudaEventSynchronize(e1));
      float t = 0;
      NUMACOMP_CUDA_CHECK(cudaEventElapsedTime(&t, e0, e1));
      ms.push_back(t);
    }
    gbs = 2.0 * static_cast<double>(bytes) / (median(ms) * 1e-3) / 1e9;
  } catch (...) {
    if (a) cudaFree(a);
    if (b) cudaFree(b);
    if (e0) cudaEventDestroy(e0);
    if (e1) cudaEventDestroy(e1);
    throw;
  }
  cudaFree(a);
  cudaFree(b);
  cudaEventDestroy(e0);
  cudaEventDestroy(e1);
  return gbs;
}

// The device engine's device-memory traffic for one frame, summed over ranks: load (read input,
// write working image: `load_px` bytes of each pixel, px when copied, the depth alone in z mode
// for a lent framebuffer), the fold receiver's blend (read both, write), each round's fused blend
// (read own piece and k-1 peer pieces, write own piece), and the gather (read results, write the
// output), and with float colour each rank's check of its own colour for NaN and infinity
// (`check_px` bytes a pixel, read once more). A lower bound on what any implementation of the
// plan moves on one GPU.
double model_bytes(const Plan& plan, std::size_t px, std::size_t out_px, std::size_t load_px,
                   std::size_t check_px) {
  const double n = static_cast<double>(plan.pixels);
  double total = 0;
  for (const RankPlan& rp : plan.rank) {
    total += n * (2.0 * static_cast<double>(load_px) + static_cast<double>(check_px));
    if (rp.fold == RankPlan::Fold::receive) total += 3.0 * n * static_cast<double>(px);
    for (const Round& rd : rp.rounds)
      total += static_cast<double>(rd.group.size() + 1) *
               static_cast<double>(rd.pieces[static_cast<std::size_t>(rd.position)].size()) *
               static_cast<double>(px);
  }
  return total + n * static_cast<double>(px + out_px);
}

// Calls f(tile, pixels) for each tile that range x of a width x height image reaches, with the
// number of its pixels in x (TileMask order; a tile may come once per row it has in x).
template <class F>
void for_range_tiles(Range x, std::int64_t width, F&& f) {
  const std::int64_t tiles_x = TileMask::across(width), side = TileMask::kSide;
  for (std::int64_t y = x.begin / width; x.size() > 0 && y <= (x.end - 1) / width; ++y) {
    const std::int64_t x0 = std::max<std::int64_t>(x.begin - y * width, 0),
                       x1 = std::min<std::int64_t>(x.end - y * width, width);
    for (std::int64_t tx = x0 / side; tx * side < x1; ++tx)
      f((y / side) * tiles_x + tx, std::min(x1, (tx + 1) * side) - std::max(x0, tx * side));
  }
}

// model_bytes with tiles (the rounds of the sparse encoding): each rank's flags (`flags`, rank
// after rank, as rank 0 gathered them) rise through the plan as the blends raise them, a source
// is read in its active tiles only, an accumulator pixel read and written where some source is
// active, the gather reads a result's active tiles and writes the whole output. The load, for a
// copied input (`copied`): the input copied (px a pixel), checked whole and its tiles found
// (`find_px`); for a lent framebuffer (`lent`): its depth rewritten in place and its empty tiles
// cleared, float colour checked in active tiles.
struct TiledBytes {
  double copied = 0, lent = 0;
};
TiledBytes tiled_round_bytes(const Plan& plan, std::vector<std::uint8_t> flags, std::int64_t width,
                             std::size_t px, std::size_t out_px, std::size_t depth_px,
                             std::size_t find_px, std::size_t check_px) {
  const double n = static_cast<double>(plan.pixels);
  const std::int64_t ntiles = TileMask::count_for(width, plan.pixels / width);
  auto mask = [&](int r) { return flags.data() + static_cast<std::size_t>(r) * ntiles; };
  const Range all{0, plan.pixels};
  TiledBytes load;
  for (int r = 0; r < plan.ranks; ++r) {
    double active = 0;
    for_range_tiles(all, width, [&](std::int64_t t, std::int64_t c) {
      if (mask(r)[t]) active += static_cast<double>(c);
    });
    load.copied += n * static_cast<double>(2 * px + find_px + check_px);
    load.lent += 2.0 * n * static_cast<double>(depth_px) + (n - active) * static_cast<double>(px) +
                 active * static_cast<double>(check_px);
  }
  double total = 0;
  // One blend of `sources` into a rank's range x; the flags it raises go to `next`.
  auto blend = [&](const std::vector<int>& sources, Range x, std::uint8_t* next) {
    for_range_tiles(x, width, [&](std::int64_t t, std::int64_t c) {
      int live = 0;
      for (int s : sources) live += mask(s)[t] != 0;
      total += static_cast<double>(c) * static_cast<double>(px) * (live + (live ? 2 : 0));
      if (live) next[t] = 1;
    });
  };
  std::vector<std::uint8_t> next = flags;
  for (int r = 0; r < plan.ranks; ++r) {
    const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
    if (rp.fold == RankPlan::Fold::receive)
      blend({rp.fold_peer}, all, next.data() + static_cast<std::size_t>(r) * ntiles);
  }
  flags = next;
  for (int q = 0; q < plan.rounds(); ++q) {
    for (int r = 0; r < plan.ranks; ++r) {
      const RankPlan& rp = plan.rank[static_cast<std::size_t>(r)];
      if (q >= static_cast<int>(rp.rounds.size())) continue;
      const Round& rd = rp.rounds[static_cast<std::size_t>(q)];
      std::vector<int> sources;
      for (std::size_t m = 0; m < rd.group.size(); ++m)
        if (static_cast<int>(m) != rd.position) sources.push_back(rd.group[m]);
      blend(sources, rd.pieces[static_cast<std::size_t>(rd.position)],
            next.data() + static_cast<std::size_t>(r) * ntiles);
    }
    flags = next;
  }
  for (int r = 0; r < plan.ranks; ++r)
    for_range_tiles(plan.rank[static_cast<std::size_t>(r)].result, width,
                    [&](std::int64_t t, std::int64_t c) {
                      if (mask(r)[t]) total += static_cast<double>(c) * static_cast<double>(px);
                    });
  total += n * static_cast<double>(out_px);
  return TiledBytes{total + load.copied, total + load.lent};
}

// The same for the one pass (CompositeOptions::one_pass): the root reads every rank's pixels once
// (in z and depth mode each rank's depth and the winner's colour) and writes the output; the
// other ranks copy their input into their working image unless it was drawn there (`lent`).
// Float colour (`checked`) is first read once more by the root's check for NaN and infinity, every
// rank's colour before the output is written. With tiles, a rank's pixels are read in its active
// tiles only (`read` of them, on average over the ranks) and the winner's colour where any rank
// is active (`any` of the tiles).
double one_pass_bytes(const Plan& plan, Mode mode, std::size_t bpp, std::size_t px,
                      std::size_t out_px, bool lent, bool checked, double read = 1,
                      double any = 1) {
  const double n = static_cast<double>(plan.pixels), P = plan.ranks;
  const double check = checked ? read * P * static_cast<double>(bpp) : 0.0;
  const double in =
      check + (mode == Mode::over ? read * P * static_cast<double>(bpp)
                                  : read * P * sizeof(float) + any * static_cast<double>(bpp));
  const double load = lent ? 0.0 : (P - 1) * 2.0 * static_cast<double>(px);
  return n * (in + static_cast<double>(out_px) + load);
}

bool same_image(const Image& a, const Image& b) {
  const ConstImageView x = a.view(), y = b.view();
  if (!(x.desc() == y.desc())) return false;
  if (std::memcmp(x.color(), y.color(), x.desc().color_bytes()) != 0) return false;
  return !x.desc().depth || std::memcmp(x.depth(), y.depth(), x.desc().depth_bytes()) == 0;
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

}  // namespace

std::string DeviceBenchResult::to_markdown() const {
  std::ostringstream o;
  std::string ks;
  for (std::size_t i = 0; i < k.size(); ++i) {
    if (i) ks += ',';
    ks += std::to_string(k[i]);
  }
  o << "GPU: " << device_name << " (" << ranks << " ranks on " << devices << " device"
    << (devices == 1 ? "" : "s") << "); image " << image << "; k = [" << ks << "]\n";
  o << "Measured device-to-device copy bandwidth: " << fixed(copy_gbs, 0)
    << " GB/s (bytes read + written)\n\n";
  o << "| path | median ms | min ms | composite ms | gather ms | bytes moved (GB, model) | "
       "bound ms | median / bound | between ranks (MB) | identical to CPU |\n";
  o << "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const DeviceBenchRow& r : rows) {
    o << "| " << r.path << " | " << fixed(r.median_ms, 3) << " | " << fixed(r.min_ms, 3) << " | "
      << fixed(r.composite_ms, 3) << " | " << fixed(r.gather_ms, 3) << " | "
      << (r.bytes_moved > 0 ? fixed(r.bytes_moved / 1e9, 3) : "n/a") << " | "
      << (r.bound_ms > 0 ? fixed(r.bound_ms, 3) : "n/a") << " | "
      << (r.bound_ms > 0 ? fixed(r.median_ms / r.bound_ms, 2) + "x" : "n/a") << " | "
      << fixed(static_cast<double>(r.bytes_sent) / 1e6, 1) << " | "
      << (r.verified ? (r.identical ? "yes" : "NO") : "not checked") << " |\n";
  }
  return o.str();
}

DeviceBenchResult run_device_bench(MPI_Comm comm, const DeviceBenchOptions& o) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const int dev = select_device(comm);
  Plan plan;
  agree(comm, [&] {
    if (dev < 0 || !cuda_usable())
      throw Error("the GPU benchmark needs a usable GPU: " +
                  (dev < 0 ? std::string("no CUDA device is visible") : cuda_unusable_reason()));
    if (o.width <= 0 || o.height <= 0) throw Error("benchmark image size must be positive");
    if (o.frames < 1 || o.warmup < 0) throw Error("benchmark needs frames >= 1 and warmup >= 0");
    plan = plan_for(o.strategy, size, o.order, o.width * o.height, 0);
  });
  const bool z = o.mode != Mode::over;  // with depth (z and depth mode)
  const std::int64_t n = o.width * o.height;
  CompositeOptions co;
  co.mode = o.mode;
  co.precision = o.precision;
  co.strategy = o.strategy;
  co.order = plan.order;
  co.root = 0;
  co.gather = true;

  DeviceBenchResult res;
  res.ranks = size;
  res.k = plan.k;
  res.image = ImageDesc{o.width, o.height, o.precision, z}.to_string() + ", " +
              std::string(to_string(o.mode)) + ", " + fixed(100.0 * o.active, 0) + "% active" +
              (o.active < 1 ? (o.rects ? " in four rectangles a rank" : " at random") : "") +
              (o.sparse ? ", sparse (tiles)" : "");
  {
    cudaDeviceProp prop{};
    NUMACOMP_CUDA_CHECK(cudaGetDeviceProperties(&prop, dev));
    res.device_name = prop.name;
    std::vector<char> all(static_cast<std::size_t>(size) * 16);
    MPI_Allgather(&prop.uuid, 16, MPI_BYTE, all.data(), 16, MPI_BYTE, comm);
    std::set<std::string> distinct;
    for (int r = 0; r < size; ++r)
      distinct.insert(std::string(all.data() + static_cast<std::size_t>(r) * 16, 16));
    res.devices = static_cast<int>(distinct.size());
  }

  // This rank's input, generated on the GPU (float, then quantised to the working format).
  const ImageDesc in_desc{o.width, o.height, o.precision, z};
  DeviceImage input(in_desc);
  {
    DeviceImage f(ImageDesc{o.width, o.height, ColorFormat::rgba32f, false});
    const std::uint32_t seed = 0x9e3779b9u * static_cast<std::uint32_t>(rank + 1);
    if (o.rects)
      cuda_synthetic_rects(reinterpret_cast<float*>(f.view().color()),
                           z ? input.view().depth() : nullptr, o.width, o.height, seed, o.active,
                           nullptr);
    else
      cuda_synthetic_image(reinterpret_cast<float*>(f.view().color()),
                           z ? input.view().depth() : nullptr, n, seed, o.active, nullptr);
    cuda_convert_color(ColorFormat::rgba32f, f.view().color(), o.precision, input.view().color(), n,
                       nullptr);
    NUMACOMP_CUDA_CHECK(cudaDeviceSynchronize());
  }

  // With tiles: this rank's TileMask, as its renderer would flag it, and the share of tiles
  // active on a rank (mean over ranks) and on any rank, for the bytes model.
  const std::int64_t ntiles = TileMask::count_for(o.width, o.height);
  struct FreeTiles {
    std::uint8_t* p = nullptr;
    ~FreeTiles() {
      if (p) cudaFree(p);
    }
  } owned_tiles;
  double tiles_read = 1, tiles_any = 1;
  std::vector<std::uint8_t> all_flags;  // rank 0: every rank's, rank after rank
  if (o.sparse) {
    NUMACOMP_CUDA_CHECK(
        cudaMalloc(reinterpret_cast<void**>(&owned_tiles.p), static_cast<std::size_t>(ntiles)));
    cuda_find_tiles(o.precision, o.mode, o.mode == Mode::depth ? nullptr : input.view().color(),
                    input.view().depth(), o.width, o.height, owned_tiles.p, nullptr, nullptr,
                    nullptr);
    std::vector<std::uint8_t> mine(static_cast<std::size_t>(ntiles)),
        all(rank == 0 ? mine.size() * static_cast<std::size_t>(size) : 0);
    NUMACOMP_CUDA_CHECK(
        cudaMemcpy(mine.data(), owned_tiles.p, mine.size(), cudaMemcpyDeviceToHost));
    MPI_Gather(mine.data(), static_cast<int>(ntiles), MPI_BYTE, all.data(),
               static_cast<int>(ntiles), MPI_BYTE, 0, comm);
    if (rank == 0 && ntiles > 0) {
      std::int64_t on = 0, any = 0;
      for (std::int64_t t = 0; t < ntiles; ++t) {
        bool a = false;
        for (int r = 0; r < size; ++r) {
          const bool f = all[static_cast<std::size_t>(r * ntiles + t)] != 0;
          on += f;
          a = a || f;
        }
        any += a;
      }
      tiles_read = static_cast<double>(on) / static_cast<double>(ntiles * size);
      tiles_any = static_cast<double>(any) / static_cast<double>(ntiles);
      all_flags = std::move(all);
    }
    double v[2] = {tiles_read, tiles_any};
    MPI_Bcast(v, 2, MPI_DOUBLE, 0, comm);
    tiles_read = v[0];
    tiles_any = v[1];
  }
  std::uint8_t* const tiles = owned_tiles.p;

  // The copy ceiling, measured by rank 0 alone while the others wait.
  MPI_Barrier(comm);
  if (rank == 0) res.copy_gbs = measure_copy_gbs();
  MPI_Bcast(&res.copy_gbs, 1, MPI_DOUBLE, 0, comm);
  const std::size_t bpp = o.mode == Mode::depth ? 0 : bytes_per_pixel(o.precision);
  const std::size_t px = bpp + (z ? sizeof(float) : 0);
  const bool checked = o.mode != Mode::depth && o.precision != ColorFormat::rgba8;
  const std::size_t check_px = checked ? bpp : 0;
  const double bytes = model_bytes(plan, px, px, px, check_px);
  double rounds_bytes = bytes;
  double lent_bytes = model_bytes(plan, px, px, z ? sizeof(float) : 0, check_px);
  if (o.sparse) {  // the rounds read active tiles only (the host-staged path stays dense)
    double b[2] = {0, 0};
    if (rank == 0) {
      const std::size_t depth_px = z ? sizeof(float) : 0, find_px = z ? sizeof(float) : bpp;
      const TiledBytes t =
          tiled_round_bytes(plan, all_flags, o.width, px, px, depth_px, find_px, check_px);
      b[0] = t.copied;
      b[1] = t.lent;
    }
    MPI_Bcast(b, 2, MPI_DOUBLE, 0, comm);
    rounds_bytes = b[0];
    lent_bytes = b[1];
  }
  const double bound_ms = bytes / (res.copy_gbs * 1e9) * 1e3;

  const ImageDesc out_desc{o.width, o.height, o.precision, z};
  DeviceImage dev_out = rank == 0 ? DeviceImage(out_desc) : DeviceImage();
  const ImageView out_view = rank == 0 ? dev_out.view() : ImageView();

  // The CPU reference result and the host-staged path.
  Image cpu_out = rank == 0 ? Image(out_desc) : Image();
  {
    Image host_in(in_desc);
    const ImageView hv = host_in.view();
    // Pin the host image so the staged path's copies run at full PCIe speed.
    NUMACOMP_CUDA_CHECK(
        cudaHostRegister(hv.color(), in_desc.color_bytes(), cudaHostRegisterDefault));
    if (z)
      NUMACOMP_CUDA_CHECK(
          cudaHostRegister(hv.depth(), in_desc.depth_bytes(), cudaHostRegisterDefault));
    if (rank == 0) {
      NUMACOMP_CUDA_CHECK(cudaHostRegister(cpu_out.view().color(), out_desc.color_bytes(),
                                           cudaHostRegisterDefault));
      if (z)
        NUMACOMP_CUDA_CHECK(cudaHostRegister(cpu_out.view().depth(), out_desc.depth_bytes(),
                                             cudaHostRegisterDefault));
    }
    Compositor cpu(comm, o.width, o.height, co);
    const ImageView cv = rank == 0 ? cpu_out.view() : ImageView();
    const int frames = o.host_staged ? o.warmup + o.frames : (o.verify ? 1 : 0);
    std::vector<double> t, tc, tg;
    for (int f = 0; f < frames; ++f) {
      MPI_Barrier(comm);
      const double t0 = now_ms();
      input.download(hv);
      const FrameStats st = cpu.composite(host_in, cv);
      if (rank == 0) dev_out.upload(cpu_out);
      const double dt = max_over(comm, now_ms() - t0);
      const FrameStats rs = reduce_stats(comm, st);
      if (f >= o.warmup) t.push_back(dt), tc.push_back(rs.composite_ms), tg.push_back(rs.gather_ms);
      if (f == frames - 1 && o.host_staged) {
        DeviceBenchRow row;
        row.path = "host-staged (D2H, CPU Compositor, H2D)";
        row.median_ms = median(t);
        row.min_ms = *std::min_element(t.begin(), t.end());
        row.composite_ms = median(tc);
        row.gather_ms = median(tg);
        row.bytes_sent = rs.bytes_sent;
        row.bound_ms = bound_ms;
        row.verified = true;  // it is the reference
        row.identical = true;
        res.rows.push_back(row);
      }
    }
    if (rank == 0) {
      cudaHostUnregister(cpu_out.view().color());
      if (z) cudaHostUnregister(cpu_out.view().depth());
    }
    cudaHostUnregister(hv.color());
    if (z) cudaHostUnregister(hv.depth());
  }

  // lent: each frame's input is copied into the engine's framebuffer before the frame (untimed),
  // as a renderer drawing there would leave it, so the frame has no input load.
  auto run_engine = [&](const std::string& name, const std::string& transport, bool lent,
                        bool one_pass) {
    DeviceBenchRow row;
    row.path = name;
    CompositeOptions go = co;
    go.device = Device::gpu;
    go.transport = transport;
    go.one_pass = one_pass;
    if (o.sparse) go.encoding = Encoding::sparse;
    Config env = Config::environment();
    env.virtual_hosts = o.virtual_hosts;
    env.timeout_s = o.timeout_s;
    Compositor engine(comm, o.width, o.height, go, env);
    if (engine.device() != Device::gpu)
      throw CollectiveError("the GPU benchmark needs a usable GPU on every rank: " +
                            engine.device_note());
    const ImageView fb = lent ? engine.framebuffer() : ImageView();
    const TileMask fb_tiles = lent && o.sparse ? engine.framebuffer_tiles() : TileMask{};
    const bool passes = engine.one_pass();
    if (passes)
      row.path += ", one pass on the root";
    else if (transport != "mpi" && size > 1)
      row.path += ", rounds";
    std::vector<double> t, tc, tg;
    for (int f = 0; f < o.warmup + o.frames; ++f) {
      if (rank == 0) {  // poison (not zeros, not a valid result): the engine must write it all
        NUMACOMP_CUDA_CHECK(cudaMemset(out_view.color(), 0xa5, out_desc.color_bytes()));
        if (z) NUMACOMP_CUDA_CHECK(cudaMemset(out_view.depth(), 0xa5, out_desc.depth_bytes()));
      }
      if (lent) {
        if (fb.color())  // none in depth mode
          NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.color(), input.view().color(), in_desc.color_bytes(),
                                         cudaMemcpyDeviceToDevice));
        if (z)
          NUMACOMP_CUDA_CHECK(cudaMemcpy(fb.depth(), input.view().depth(), in_desc.depth_bytes(),
                                         cudaMemcpyDeviceToDevice));
        if (fb_tiles.flags)
          NUMACOMP_CUDA_CHECK(cudaMemcpy(fb_tiles.flags, tiles, static_cast<std::size_t>(ntiles),
                                         cudaMemcpyDeviceToDevice));
        NUMACOMP_CUDA_CHECK(cudaDeviceSynchronize());
      }
      MPI_Barrier(comm);
      const double t0 = now_ms();
      const FrameStats st =
          lent ? engine.composite(fb, out_view) : engine.composite(input, out_view);
      const double dt = max_over(comm, now_ms() - t0);
      const FrameStats rs = reduce_stats(comm, st);
      if (f >= o.warmup) t.push_back(dt), tc.push_back(rs.composite_ms), tg.push_back(rs.gather_ms);
      row.bytes_sent = rs.bytes_sent;
    }
    row.median_ms = median(t);
    row.min_ms = *std::min_element(t.begin(), t.end());
    row.composite_ms = median(tc);
    row.gather_ms = median(tg);
    row.bytes_moved =
        passes ? one_pass_bytes(plan, o.mode, bpp, px, px, lent, checked, tiles_read, tiles_any)
        : transport == "mpi" ? bytes  // pieces through host memory carry no tiles
        : lent               ? lent_bytes
                             : rounds_bytes;
    row.bound_ms = row.bytes_moved / (res.copy_gbs * 1e9) * 1e3;
    if (o.verify) {
      int same = 1;
      if (rank == 0) {
        Image got(out_desc);
        dev_out.download(got.view());
        same = same_image(got, cpu_out) ? 1 : 0;
      }
      MPI_Bcast(&same, 1, MPI_INT, 0, comm);
      row.verified = true;
      row.identical = same != 0;
    }
    res.rows.push_back(row);
  };

  // The rounds where the engine would take one pass, for comparison.
  const bool both = o.rounds && res.devices == 1 && size > 1;
  if (both) run_engine("device engine, cuda-ipc (P2P read+blend)", "auto", false, false);
  run_engine("device engine, cuda-ipc (P2P read+blend)", "auto", false, true);
  if (o.framebuffer) {
    if (both)
      run_engine("device engine, cuda-ipc, lent framebuffer (no input load)", "auto", true, false);
    run_engine("device engine, cuda-ipc, lent framebuffer (no input load)", "auto", true, true);
  }
  if (o.staged_mpi) run_engine("device engine, staged via host memory (MPI)", "mpi", false, true);
  return res;
}

}  // namespace numacomp
