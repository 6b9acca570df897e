// `numacomp bench`: times compositing variants (strategy x precision) on the same images. The
// variants run interleaved, frame by frame, with the starting variant rotating, so machine noise
// (other jobs, frequency changes) falls on every variant alike instead of on whichever ran last.
//
// Structure for later options: a variant is data (what to run) plus its Compositor and samples;
// make_variants() builds the list from the flags and measure() times one frame of one variant.
// New dimensions (transport, scene) add fields to Variant and loops to make_variants().
//
// The bound. Before the variants run, every rank measures the machine's copy bandwidth (memcpy),
// alone and all at once, and each variant is reported against the time its frame's memory traffic
// takes at that bandwidth (collectives/bound.hpp): `x bound` says how far a variant is from what
// the memory allows, where `ratio` only compares variants with each other.
#include <algorithm>
#include <barrier>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "apps/accuracy.hpp"
#include "apps/commands.hpp"
#include "apps/options.hpp"
#include "apps/scene.hpp"
#include "apps/stats.hpp"
#include "collectives/bound.hpp"
#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/resources.hpp"
#ifdef NUMACOMP_HAVE_CUDA
#include "collectives/cuda/device_bench.hpp"
#endif

namespace numacomp::apps {

namespace {

struct Options {
  std::int64_t width = 512, height = 512;
  std::vector<std::string> precisions{"rgba32f"};
  std::vector<std::string> strategies{"auto,bswap,direct"};
  std::vector<std::string> transports{"auto"};
  std::string device = "cpu";
  bool accuracy = false;
  std::vector<std::string> modes{"z"};
  int frames = 20, warmup = 3;
  std::vector<double> active{1.0};  // one value for every rank, or one per rank
  std::string scene;                // scale1 | scale2: the seed paper's per-GPU active ratios
  std::vector<std::string> encodings{"dense,sparse"};
  std::vector<std::string> inputs{"copy"};     // copy | framebuffer (lent), a list
  std::vector<std::string> outputs{"caller"};  // caller | lent (the root's result buffer), a list
  std::string pattern = "rows";
  int root = 0;
  std::uint32_t seed = 1;
  std::string json;
  int copy_mib = 64;  // per rank, to measure the copy bandwidth; 0 skips it (no bound)
  int threads = 0;    // per rank; 0: NUMACOMP_THREADS, else the cores each rank has
};

struct Variant {
  bool show_mode = false;  // several modes in one run: the label names the variant's
  Encoding encoding = Encoding::dense;
  Strategy strategy;
  ColorFormat precision = ColorFormat::rgba32f;
  bool lent = false;         // the input is drawn into comp->framebuffer() before every frame
  bool lent_result = false;  // the root's output is comp->result_buffer()
  std::unique_ptr<Compositor> comp;
  // The images in the variant's own format, as a renderer producing that format would hand them
  // over, so the time is compositing rather than format conversion.
  Image input, output;
  FrameSeries series;
  FrameTraffic traffic;  // what the frame must read and write (the model, not a measurement)

  std::string label() const {
    return (show_mode ? std::string(to_string(comp->options().mode)) + " " : std::string()) +
           std::string(comp->transport_name()) + " " + std::string(to_string(encoding)) + " " +
           strategy.to_string() + " " + std::string(to_string(precision)) + (lent ? " fb" : "") +
           (lent_result ? " lr" : "");
  }
};

// Splits a strategy list on commas, keeping a radix-k vector together: "bswap,radixk:2,2,direct"
// is bswap, radixk:2,2 and direct (a bare number continues the radixk before it).
std::vector<std::string> split_strategies(const std::vector<std::string>& args) {
  std::vector<std::string> out;
  for (const std::string& tok : split_list(args, "--strategy")) {
    if (std::isdigit(static_cast<unsigned char>(tok[0])) && !out.empty() &&
        out.back().rfind("radixk:", 0) == 0)
      out.back() += "," + tok;
    else
      out.push_back(tok);
  }
  return out;
}

// Every (transport, encoding, strategy, precision) of one mode, precisions innermost, each with its
// own Compositor and its copies of `image` (and of the root's output) in its precision.
// Collective: a bad entry gives every rank the same error.
std::vector<Variant> make_variants(MPI_Comm comm, const Options& opt, Mode mode, const Image& image,
                                   bool show_mode) {
  std::vector<Strategy> strategies;
  std::vector<ColorFormat> precisions;
  std::vector<std::string> transports;
  std::vector<Encoding> encodings;
  std::vector<bool> lent, lent_results;
  agree(comm, [&] {
    for (const std::string& o : split_list(opt.outputs, "--output")) {
      if (o != "caller" && o != "lent")
        throw Error("unknown output '" + o + "' in --output (expected caller or lent)");
      lent_results.push_back(o == "lent");
    }
    for (const std::string& i : split_list(opt.inputs, "--input")) {
      if (i != "copy" && i != "framebuffer")
        throw Error("unknown input '" + i + "' in --input (expected copy or framebuffer)");
      lent.push_back(i == "framebuffer");
    }
    for (const std::string& e : split_list(opt.encodings, "--encoding"))
      encodings.push_back(parse_encoding(e));
    for (const std::string& t : split_list(opt.transports, "--transport")) {
      if (t != "auto" && t != "mpi" && t != "shm")
        throw Error("unknown transport '" + t + "' in --transport (expected auto, mpi or shm)");
      transports.push_back(t);
    }
    for (const std::string& s : split_strategies(opt.strategies)) {
      strategies.push_back(Strategy::parse(s));
      resolve_k(strategies.back(), comm_size(comm));
    }
    for (const std::string& p : split_list(opt.precisions, "--precision"))
      precisions.push_back(parse_color_format(p));
  });
  std::vector<Variant> variants;
  for (const std::string& t : transports)
    for (Encoding e : encodings)
      for (const Strategy& s : strategies) {
        for (ColorFormat p : precisions)
          for (bool fb : lent)
            for (bool lr : lent_results) {
              Variant v;
              v.show_mode = show_mode;
              v.lent = fb;
              v.lent_result = lr;
              v.strategy = s;
              v.encoding = e;
              v.precision = p;
              CompositeOptions co;
              co.mode = mode;
              co.precision = p;
              co.strategy = s;
              co.root = opt.root;
              co.transport = t;
              co.encoding = e;
              co.threads = opt.threads;
              co.lend_result = lr;
              v.comp = std::make_unique<Compositor>(comm, opt.width, opt.height, co);
              v.input = Image(ImageDesc{opt.width, opt.height, p, mode != Mode::over});
              convert(image, v.input.view());
              if (comm_rank(comm) == opt.root && !lr) v.output = Image(v.input.desc());
              variants.push_back(std::move(v));
            }
      }
  return variants;
}

// Times one frame of one variant: all ranks start together, and the result is reduced over ranks
// (max time, total bytes). Collective.
FrameStats measure(Variant& v) {
  ConstImageView in = v.input;
  if (v.lent) {  // the renderer's part, not timed: it draws into the lent framebuffer
    const ImageView fb = v.comp->framebuffer();
    const ConstImageView src = v.input;
    if (fb.color() && src.color())
      std::memcpy(fb.color(), src.color(), static_cast<std::size_t>(src.desc().color_bytes()));
    if (fb.depth() && src.depth())
      std::memcpy(fb.depth(), src.depth(), static_cast<std::size_t>(src.desc().depth_bytes()));
    in = fb;
  }
  MPI_Barrier(v.comp->comm());
  const ImageView out = v.lent_result                  ? v.comp->result_buffer()
                        : v.output.desc().pixels() > 0 ? v.output.view()
                                                       : ImageView{};
  return reduce_stats(v.comp->comm(), v.comp->composite(in, out));
}

// Waits in a barrier without spinning: ranks that share cores with one that is being timed must
// leave it the CPU, whatever MPI's own waiting policy is.
void idle_barrier(MPI_Comm comm) {
  MPI_Request req;
  MPI_Ibarrier(comm, &req);
  for (int done = 0;;) {
    MPI_Test(&req, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

// The copy bandwidth in bytes touched per second (a memcpy of B bytes reads B and writes B):
// `single` with the root copying while the others sleep, `aggregate` with every rank copying at
// once (all ranks' bytes over the slowest rank's time), each the median of `reps` repetitions.
// Each rank copies with the threads it composites with (`threads`, each a contiguous share of
// the buffer, timed from a common start to the last one's end), so that the bound of a rank
// that composites with several threads is what its threads can copy, not what one can. The
// buffers are written before timing, so page faults are not timed. Collective.
Bandwidth measure_bandwidth(MPI_Comm comm, int root, std::size_t bytes, int reps, int threads) {
  if (bytes == 0) return {};
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  const auto team = static_cast<std::size_t>(std::max(threads, 1));
  std::vector<std::byte> src, dst;
  agree(comm, [&] {  // a rank that cannot allocate them stops every rank, before any waits
    src.assign(bytes, std::byte{1});
    dst.assign(bytes, std::byte{0});
  });
  volatile std::byte sink{};  // one byte of every copy is read, so no copy can be left out
  // Thread i copies share i (shares end on 64-byte multiples, the last takes the rest).
  auto share = [&](std::size_t i) {
    const std::size_t step = (bytes / team + 63) / 64 * 64;
    const std::size_t b = std::min(bytes, i * step);
    return std::pair{b, i + 1 == team ? bytes : std::min(bytes, b + step)};
  };
  auto copy_ms = [&] {
    std::chrono::steady_clock::time_point t0, t1;
    if (team == 1) {
      t0 = std::chrono::steady_clock::now();
      std::memcpy(dst.data(), src.data(), bytes);
      t1 = std::chrono::steady_clock::now();
    } else {
      // The threads start together after the first barrier and the clock stops when the last
      // of them reaches the second, so their start-up is not timed.
      std::barrier start(static_cast<std::ptrdiff_t>(team) + 1),
          done(static_cast<std::ptrdiff_t>(team) + 1);
      std::vector<std::thread> workers;
      for (std::size_t i = 0; i < team; ++i)
        workers.emplace_back([&, i] {
          start.arrive_and_wait();
          const auto [b, e] = share(i);
          std::memcpy(dst.data() + b, src.data() + b, e - b);
          done.arrive_and_wait();
        });
      start.arrive_and_wait();
      t0 = std::chrono::steady_clock::now();
      done.arrive_and_wait();
      t1 = std::chrono::steady_clock::now();
      for (std::thread& t : workers) t.join();
    }
    sink = dst[bytes - 1];
    return std::chrono::duration<double, std::milli>(t1 - t0).count();
  };
  copy_ms();  // caches, TLB and frequency settle
  const double touched = 2.0 * static_cast<double>(bytes);
  std::vector<double> single, aggregate;
  for (int i = 0; i < reps; ++i) {
    idle_barrier(comm);
    double t = copy_ms();
    idle_barrier(comm);
    MPI_Allreduce(MPI_IN_PLACE, &t, 1, MPI_DOUBLE, MPI_MAX, comm);
    aggregate.push_back(ranks * touched / (t * 1e-3));
  }
  for (int i = 0; i < reps; ++i) {
    idle_barrier(comm);
    double t = rank == root ? copy_ms() : 0;
    idle_barrier(comm);
    MPI_Bcast(&t, 1, MPI_DOUBLE, root, comm);
    single.push_back(touched / (t * 1e-3));
  }
  return Bandwidth{median(single), median(aggregate), static_cast<int>(team)};
}

// The model's bytes for one variant's frame (every rank computes the same).
FrameTraffic variant_traffic(const Variant& v, const std::vector<double>& active) {
  const Compositor& c = *v.comp;
  TrafficOptions o;
  o.wire = c.wire();
  o.encoding = c.options().encoding;
  o.input_color = v.input.desc().color;
  o.input_depth = v.input.desc().depth;
  // Only the root holds the output; it has the input's description.
  o.output_color = v.input.desc().color;
  o.output_depth = v.input.desc().depth;
  o.gather = c.options().gather;
  o.root = c.options().root;
  o.lent = v.lent;
  // Every rank writes its own part only where all of them map the root's memory.
  o.lent_result = v.lent_result && c.transport_name() == "shm";
  return frame_traffic(c.plan(), active, o);
}

std::string format_bytes(std::uint64_t b) {
  char buf[32];
  if (b >= (1u << 20))
    std::snprintf(buf, sizeof buf, "%.2f MiB", static_cast<double>(b) / (1 << 20));
  else if (b >= 1024)
    std::snprintf(buf, sizeof buf, "%.1f KiB", static_cast<double>(b) / 1024);
  else
    std::snprintf(buf, sizeof buf, "%llu B", static_cast<unsigned long long>(b));
  return buf;
}

// Each rank's fraction of active pixels: --scene's per-GPU ratios from the seed paper (section 5.3;
// cycled when there are not 4 ranks), else --active (one value for all, or one per rank).
std::vector<double> active_fractions(const Options& opt, int ranks) {
  std::vector<double> list = opt.active;
  if (opt.scene == "scale1")
    list = {0.10, 0.15, 0.17, 0.24};
  else if (opt.scene == "scale2")
    list = {0.18, 0.30, 0.33, 0.43};
  else if (!opt.scene.empty())
    throw Error("unknown --scene '" + opt.scene + "' (expected scale1 or scale2)");
  else if (list.size() != 1 && static_cast<int>(list.size()) != ranks)
    throw Error("--active needs one fraction or one per rank (" + std::to_string(ranks) +
                "), got " + std::to_string(list.size()));
  for (double a : list)
    if (!(a >= 0 && a <= 1)) throw Error("--active fractions must lie in [0, 1]");
  std::vector<double> out(static_cast<std::size_t>(ranks));
  for (int r = 0; r < ranks; ++r)
    out[static_cast<std::size_t>(r)] = list[static_cast<std::size_t>(r) % list.size()];
  return out;
}

std::string join_fractions(const std::vector<double>& v) {
  std::string s;
  char buf[16];
  for (std::size_t i = 0; i < v.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%s%.2f", i ? "," : "", v[i]);
    s += buf;
  }
  return s;
}

// Prints the table and writes the JSON file (root only).
// What the measured frames added to the processes: the largest growth on any rank of resident
// memory, open descriptors and mappings, between the end of the warm-up and the last frame. A few
// MiB of resident memory are the MPI and C libraries' pools settling; descriptors and mappings
// must not change at all.
struct Growth {
  long resident_kib = 0, descriptors = 0, mappings = 0;
  static constexpr long kSlackKib = 4096;
  bool flat() const { return resident_kib <= kSlackKib && descriptors == 0 && mappings == 0; }
};

Growth max_growth(MPI_Comm comm, const ProcessUsage& before, const ProcessUsage& after) {
  long g[3] = {after.resident_kib - before.resident_kib, after.descriptors - before.descriptors,
               after.mappings - before.mappings};
  MPI_Allreduce(MPI_IN_PLACE, g, 3, MPI_LONG, MPI_MAX, comm);
  return {g[0], g[1], g[2]};
}

void report(const Options& opt, const std::vector<Variant>& variants, int ranks,
            const std::vector<double>& active, const Bandwidth& bw, const Growth& growth) {
  const double base = variants.empty() ? 0 : variants[0].series.composite_median();
  std::string modes;  // "z" or "z,depth"
  for (const std::string& m : split_list(opt.modes, "--mode"))
    modes += (modes.empty() ? "" : ",") + m;
  std::printf(
      "numacomp bench: %d ranks, %lldx%lld, %s mode, active %s%s%s (%s), %d frame(s) after %d "
      "warmup\n",
      ranks, static_cast<long long>(opt.width), static_cast<long long>(opt.height), modes.c_str(),
      join_fractions(active).c_str(), opt.scene.empty() ? "" : " scene ", opt.scene.c_str(),
      opt.pattern.c_str(), opt.frames, opt.warmup);
  constexpr double kGiB = 1024.0 * 1024 * 1024;
  if (bw.single > 0)
    std::printf(
        "  copy bandwidth (memcpy of %d MiB a rank by its %d compositing thread%s, bytes read + "
        "written): 1 rank %.2f GiB/s, %d ranks at once %.2f GiB/s\n",
        opt.copy_mib, bw.threads, bw.threads == 1 ? "" : "s", bw.single / kGiB, ranks,
        bw.aggregate / kGiB);
  else
    std::printf("  copy bandwidth not measured (--copy-mib 0): no bound\n");
  if (!variants.empty())
    std::printf("  threads per rank: %d (the root's)\n", variants.front().comp->threads());
  std::printf("  times are the max over ranks of one frame; median and min over frames\n");
  std::printf(
      "  resources over the measured frames (largest growth on a rank): resident memory %ld KiB, "
      "open descriptors %ld, mappings %ld: %s\n",
      growth.resident_kib, growth.descriptors, growth.mappings, growth.flat() ? "flat" : "GROWING");
  std::printf(
      "  touched: bytes a frame must read and write, all ranks (model, collectives/bound.hpp)\n");
  std::printf("  x bound: median composite + gather over the larger of touched at the %d-rank\n",
              ranks);
  std::printf("  bandwidth and the busiest rank's bytes at the 1-rank bandwidth\n");
  std::printf("  %-34s %-10s %21s %21s %9s %13s %7s %13s %8s\n", "variant", "k",
              "composite ms med/min", "gather ms med/min", "frame ms", "sent/frame", "ratio",
              "touched", "x bound");
  nlohmann::json jv = nlohmann::json::array();
  for (const Variant& v : variants) {
    const FrameSeries& s = v.series;
    const double ratio = base > 0 ? s.composite_median() / base : 0;
    const Bound b = frame_bound(v.traffic, bw);
    const double x_bound = b.ms() > 0 ? s.frame_median() / b.ms() : 0;
    char xb[16] = "-";
    if (b.ms() > 0) std::snprintf(xb, sizeof xb, "%.2f", x_bound);
    std::printf("  %-34s %-10s %10.3f %10.3f %10.3f %10.3f %9.3f %13s %7.2f %13s %8s\n",
                v.label().c_str(), plan_label(v.comp->plan()).c_str(), s.composite_median(),
                minimum(s.composite_ms), s.gather_median(), minimum(s.gather_ms), s.frame_median(),
                format_bytes(s.bytes_per_frame()).c_str(), ratio,
                format_bytes(v.traffic.total()).c_str(), xb);
    nlohmann::json j = stats_json(*v.comp, s, opt.width, opt.height);
    j["composite_ms_min"] = minimum(s.composite_ms);
    j["gather_ms_min"] = minimum(s.gather_ms);
    j["ratio"] = ratio;
    j["frame_ms"] = s.frame_median();
    j["input"] = v.lent ? "framebuffer" : "copy";
    j["output"] = v.lent_result ? "lent" : "caller";
    j["touched_bytes"] = v.traffic.total();
    j["touched_max_rank_bytes"] = v.traffic.max_rank();
    if (b.ms() > 0) {  // null without a measured bandwidth
      j["bound_ms"] = b.ms();
      j["bound_single_ms"] = b.single_ms;
      j["bound_aggregate_ms"] = b.aggregate_ms;
      j["x_bound"] = x_bound;
    } else {
      j["bound_ms"] = j["x_bound"] = nullptr;
    }
    jv.push_back(j);
  }
  std::fflush(stdout);
  if (!opt.json.empty()) {
    const nlohmann::json jbw{{"copy_bytes", static_cast<std::uint64_t>(opt.copy_mib) << 20},
                             {"single_bytes_per_s", bw.single},
                             {"aggregate_bytes_per_s", bw.aggregate},
                             {"threads_per_rank", bw.threads}};
    nlohmann::json j{{"ranks", ranks},
                     {"width", opt.width},
                     {"height", opt.height},
                     {"mode", modes},
                     {"active", active},
                     {"pattern", opt.pattern},
                     {"frames", opt.frames},
                     {"warmup", opt.warmup},
                     {"seed", opt.seed},
                     {"threads", variants.empty() ? 0 : variants.front().comp->threads()},
                     {"bandwidth", jbw},
                     {"resources",
                      {{"resident_kib_growth", growth.resident_kib},
                       {"descriptors_growth", growth.descriptors},
                       {"mappings_growth", growth.mappings},
                       {"flat", growth.flat() ? 1 : 0}}},
                     {"variants", jv}};
    write_json_atomically(opt.json, j);
  }
}

// `--device gpu`: the device engine on images in GPU memory (CUDA IPC between ranks of one host),
// against the bytes-moved bound and the host-staged path; see collectives/cuda/device_bench.hpp.
int run_gpu(const Options& opt, Mode mode) {
#ifdef NUMACOMP_HAVE_CUDA
  MPI_Comm comm = MPI_COMM_WORLD;
  DeviceBenchOptions o;
  agree(comm, [&] {
    o.width = opt.width;
    o.height = opt.height;
    o.mode = mode;
    o.active = active_fractions(opt, comm_size(comm)).at(0);
    o.rects = opt.pattern == "rects";
    o.sparse = parse_encoding(split_list(opt.encodings, "--encoding").at(0)) == Encoding::sparse;
    o.frames = opt.frames;
    o.warmup = opt.warmup;
    o.precision = parse_color_format(split_list(opt.precisions, "--precision").at(0));
    o.strategy = Strategy::parse(split_strategies(opt.strategies).at(0));
  });
  const DeviceBenchResult r = run_device_bench(comm, o);
  int bad = 0;
  if (comm_rank(comm) == 0) {
    std::printf("%s\n", r.to_markdown().c_str());
    for (const DeviceBenchRow& row : r.rows)
      if (row.verified && !row.identical) bad = 1;
  }
  MPI_Bcast(&bad, 1, MPI_INT, 0, comm);
  if (bad) throw CollectiveError("a GPU path's result differs from the CPU Compositor's");
  return 0;
#else
  (void)opt;
  (void)mode;
  throw CollectiveError("built without CUDA: --device gpu is unavailable");
#endif
}

int run(const Options& opt) {
  MPI_Comm comm = MPI_COMM_WORLD;
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  std::vector<Mode> modes;
  agree(comm, [&] {
    for (const std::string& m : split_list(opt.modes, "--mode")) {
      modes.push_back(parse_mode(m));
      if (std::count(modes.begin(), modes.end(), modes.back()) > 1)
        throw Error("--mode lists " + m + " twice");
    }
    if (opt.width <= 0 || opt.height <= 0)
      throw Error("--width and --height must be positive, got " + std::to_string(opt.width) + "x" +
                  std::to_string(opt.height));
    if (opt.root < 0 || opt.root >= ranks)
      throw Error("--root " + std::to_string(opt.root) + " is not a rank of this job (0.." +
                  std::to_string(ranks - 1) + ")");
    if (rank == opt.root && !opt.json.empty()) check_output_path(opt.json, "--json");
  });
  // `--transport cuda` is the GPU comparison: its table holds every GPU path side by side (CUDA
  // IPC, staged through host memory over MPI, and D2H + CPU Compositor + H2D) on the same device
  // images, which CPU variants do not share, so it stands alone.
  bool cuda = false;
  agree(comm, [&] {
    const std::vector<std::string> t = split_list(opt.transports, "--transport");
    cuda = std::find(t.begin(), t.end(), "cuda") != t.end();
    if (cuda && t.size() > 1)
      throw Error(
          "--transport cuda runs alone: it compares the GPU paths (cuda-ipc, host-staged MPI, "
          "D2H + CPU + H2D) side by side on images in GPU memory");
  });
  agree(comm, [&] {
    if (opt.device != "gpu" && !cuda) return;
    if (modes.size() != 1)
      throw Error("the GPU benchmark measures one mode (z, over or depth), not " +
                  std::to_string(modes.size()));
    if (opt.pattern == "rows" &&
        std::any_of(opt.active.begin(), opt.active.end(), [](double a) { return a < 1; }))
      throw Error(
          "--device gpu lays out --active's pixels with --pattern random or rects, not rows");
  });
  if (opt.device == "gpu" || cuda) return run_gpu(opt, modes[0]);
  std::vector<double> active;
  agree(comm, [&] { active = active_fractions(opt, ranks); });
  // One run holds every mode's variants, so their times are measured side by side. z and depth
  // mode composite the same images (depth mode reads only their depth).
  std::vector<Variant> variants;
  for (const Mode mode : modes) {
    Image input;
    agree(comm, [&] {
      input = synthetic_part(opt.width, opt.height, mode, active[static_cast<std::size_t>(rank)],
                             rank, ranks, opt.seed, parse_pattern(opt.pattern));
    });
    for (Variant& v : make_variants(comm, opt, mode, input, modes.size() > 1)) {
      v.traffic = variant_traffic(v, active);
      variants.push_back(std::move(v));
    }
  }
  // Measured in the same run, so the bound reflects the machine as it is now (other jobs
  // included), with the threads the variants composite with on this rank.
  int threads = 1;
  for (const Variant& v : variants) threads = std::max(threads, v.comp->threads());
  const Bandwidth bw =
      measure_bandwidth(comm, opt.root, static_cast<std::size_t>(opt.copy_mib) << 20, 5, threads);

  const std::size_t n = variants.size();
  for (Variant& v : variants) v.series.reserve(static_cast<std::size_t>(opt.frames));
  ProcessUsage before = process_usage();
  for (int f = 0; f < opt.warmup + opt.frames; ++f) {
    if (f == opt.warmup) before = process_usage();
    for (std::size_t i = 0; i < n; ++i) {
      Variant& v = variants[(i + static_cast<std::size_t>(f)) % n];
      const FrameStats s = measure(v);
      if (f >= opt.warmup) v.series.add(s);
    }
  }

  const Growth growth = max_growth(comm, before, process_usage());
  // The root reports; agreed, so a failure to write the JSON file ends every rank the same way.
  agree(comm, [&] {
    if (rank == opt.root) report(opt, variants, ranks, active, bw, growth);
  });
  return 0;
}

}  // namespace

Command register_bench(CLI::App& app) {
  auto opt = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "bench", "Time compositing strategies and precisions side by side on synthetic images");
  sub->add_option("--width", opt->width, "Image width")->capture_default_str();
  sub->add_option("--height", opt->height, "Image height")->capture_default_str();
  sub->add_option("--precision", opt->precisions, "Comma-separated formats: rgba8,rgba16f,rgba32f")
      ->capture_default_str();
  sub->add_option("--strategy", opt->strategies,
                  "Comma-separated strategies, e.g. bswap,direct,root,radixk:2,2 (numbers after "
                  "radixk: belong to it)")
      ->capture_default_str();
  sub->add_option("--transport", opt->transports,
                  "Comma-separated transports to compare: auto, mpi (point-to-point messages), shm "
                  "(zero-copy shared memory); or cuda alone (the same as --device gpu)")
      ->capture_default_str();
  sub->add_option("--device", opt->device,
                  "cpu, or gpu: images in GPU memory, the device engine over CUDA IPC against the "
                  "bytes-moved bound and the host-staged path (first --precision and --strategy)")
      ->check(CLI::IsMember({"cpu", "gpu"}))
      ->capture_default_str();
  sub->add_option("--mode", opt->modes,
                  "z, over or depth (depth alone travels and is composited); a comma list measures "
                  "each side by side")
      ->delimiter(',')
      ->check(CLI::IsMember({"z", "over", "depth"}))
      ->capture_default_str();
  sub->add_option("--frames", opt->frames, "Measured frames per variant")
      ->check(counts_from(1))
      ->capture_default_str();
  sub->add_option("--warmup", opt->warmup, "Unmeasured frames per variant first")
      ->check(counts_from(0))
      ->capture_default_str();
  sub->add_option(
         "--active", opt->active,
         "Fraction of pixels that are not empty: one for every rank, or R0,R1,... per rank")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option(
         "--encoding", opt->encodings,
         "Comma-separated encodings to compare: dense (every pixel), sparse (active pixels)")
      ->capture_default_str();
  sub->add_option("--input", opt->inputs,
                  "Comma-separated inputs to compare: copy (the caller's buffer), framebuffer "
                  "(drawn into the Compositor's lent framebuffer first, untimed)")
      ->capture_default_str();
  sub->add_option("--output", opt->outputs,
                  "Comma-separated outputs to compare: caller (the root's own image), lent (the "
                  "Compositor's result buffer, which mapped ranks write their parts into)")
      ->capture_default_str();
  sub->add_option("--pattern", opt->pattern,
                  "Where --active's pixels lie: rows (one run of rows), rects (four rectangles a "
                  "rank), random (each pixel independently)")
      ->check(CLI::IsMember({"rows", "rects", "random"}))
      ->capture_default_str();
  sub->add_option("--root", opt->root, "Rank that gathers the result")->capture_default_str();
  sub->add_option("--copy-mib", opt->copy_mib,
                  "MiB each rank copies to measure the copy bandwidth of the bound (0: no bound)")
      ->check(CLI::Range(0, 4096))
      ->capture_default_str();
  add_threads_option(sub, opt->threads);
  sub->add_option("--seed", opt->seed, "Seed of the synthetic images")->capture_default_str();
  sub->add_option("--json", opt->json, "Write the results as JSON to this file (root)");
  auto acc = std::make_shared<AccuracyOptions>();
  sub->add_flag("--accuracy", opt->accuracy,
                "Accuracy against speed: every precision (and wire precision) on the same scenes, "
                "time, bytes and error against the float64 reference side by side, with a plot");
  add_accuracy_options(sub, *acc, false);
  return [opt, acc, sub] {
    if (!opt->accuracy) {
      // --scene is shared with --accuracy: here it names the seed paper's scale1 or scale2.
      Options o = *opt;
      if (sub->count("--scene")) o.scene = acc->scenes.empty() ? "" : acc->scenes.front();
      return run(o);
    }
    AccuracyOptions a = *acc;
    a.width = opt->width;
    a.height = opt->height;
    a.frames = opt->frames;
    a.warmup = opt->warmup;
    a.root = opt->root;
    a.seed = opt->seed;
    a.json = opt->json;
    if (sub->count("--precision")) a.variants = opt->precisions;
    if (sub->count("--strategy")) {
      const std::vector<std::string> s = split_strategies(opt->strategies);
      if (s.size() != 1)
        throw CollectiveError("--accuracy takes one --strategy, got " + std::to_string(s.size()));
      a.strategy = s[0];
    }
    a.transport = split_list(opt->transports, "--transport").at(0);
    return run_accuracy_bench(MPI_COMM_WORLD, a);
  };
}

}  // namespace numacomp::apps
