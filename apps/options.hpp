// Compositing options that `numacomp composite` and `numacomp render` share, as CLI11 options and
// as the checked CompositeOptions they turn into.
#pragma once

#include <mpi.h>

#include <functional>
#include <limits>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "apps/stats.hpp"
#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "collectives/sparse.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"
#include "runtime/image.hpp"
#include "runtime/sanitize.hpp"
#include "runtime/watchdog.hpp"
#ifdef NUMACOMP_HAVE_CUDA
#include "collectives/cuda/device.hpp"
#endif

namespace numacomp::apps {

struct CompositeFlags {
  std::string mode;  // empty: the command decides (composite: from the inputs; render: z)
  std::string order;
  std::string strategy = "auto";
  std::string precision = "rgba32f";
  int root = 0;
  int frames = 1;
  std::string stats;
  std::string transport;   // empty: NUMACOMP_TRANSPORT, else auto
  std::string encoding;    // empty: sparse on the CPU, dense on the GPU
  std::string wire_color;  // empty: the precision
  std::string wire_depth = "f32";
  std::vector<double> depth_range;  // near, far (needed by u16/u24 wire depth)
  bool opaque = false;
  bool interleave = false;
  std::string sanitize = "off";
  bool locality = false;
  std::string topology;  // hwloc XML or `numacomp topo --save` file; empty: NUMACOMP_TOPOLOGY
  std::string device = "cpu";
  std::string one_pass = "on";  // CompositeOptions::one_pass
  int threads = 0;              // 0: NUMACOMP_THREADS, else the cores each rank has
  double timeout = -1;          // seconds; < 0: NUMACOMP_TIMEOUT
};

// Whole-number options: their errors name the bounds ("Value -1 not in range 1 to 2147483647"),
// where CLI11's PositiveNumber and NonNegativeNumber name the largest double.
inline CLI::Range counts_from(int least) {
  return CLI::Range(least, std::numeric_limits<int>::max());
}

// --threads, as composite, render and bench take it.
inline void add_threads_option(CLI::App* sub, int& threads) {
  sub->add_option("--threads", threads,
                  "Threads each rank composites with (0: NUMACOMP_THREADS, else the cores of its "
                  "CPU binding shared among the ranks bound to them; 1 when oversubscribed)")
      ->check(counts_from(0))
      ->capture_default_str();
}

inline void add_composite_flags(CLI::App* sub, CompositeFlags& f, const std::string& mode_help) {
  sub->add_option("--mode", f.mode, mode_help)->check(CLI::IsMember({"z", "over", "depth"}));
  sub->add_option("--order", f.order,
                  "Visibility order front to back for over mode, a permutation of 0..P-1 such as "
                  "3,1,0,2 (default 0,1,...,P-1)");
  sub->add_option("--strategy", f.strategy,
                  "auto, bswap (binary swap), direct (direct send), root (every image blended on "
                  "the root) or radixk:K1,K2,... (the k factors must multiply to the number of "
                  "ranks)")
      ->capture_default_str();
  sub->add_option("--precision", f.precision,
                  "Format composited and sent: rgba8, rgba16f or rgba32f")
      ->check(CLI::IsMember({"rgba8", "rgba16f", "rgba32f"}))
      ->capture_default_str();
  sub->add_option("--root", f.root, "Rank that gathers and writes the result")
      ->capture_default_str();
  sub->add_option("--frames", f.frames,
                  "Composite this many times; times are the median over frames")
      ->check(counts_from(1))
      ->capture_default_str();
  sub->add_option("--stats", f.stats, "Write statistics as JSON to this file (root)");
  sub->add_option(
         "--transport", f.transport,
         "auto (shared memory between ranks of one host, MPI messages between hosts), mpi or "
         "shm; with --device gpu|auto also cuda (CUDA IPC required between ranks of a host); "
         "default NUMACOMP_TRANSPORT or auto")
      ->check(CLI::IsMember({"auto", "mpi", "shm", "cuda"}));
  sub->add_option("--encoding", f.encoding,
                  "sparse: only active pixels travel (on the CPU in runs, never more than dense "
                  "plus a header; on the GPU the pixels of empty 32x32 tiles are not read), "
                  "dense: every pixel; default: sparse on the CPU, dense on the GPU")
      ->check(CLI::IsMember({"dense", "sparse"}));
  sub->add_option("--wire-color", f.wire_color,
                  "Colour precision on the wire when narrower than --precision: rgba8 or rgba16f")
      ->check(CLI::IsMember({"rgba8", "rgba16f", "rgba32f"}));
  sub->add_option("--wire-depth", f.wire_depth,
                  "Depth on the wire: f32, or u16/u24 quantised over --depth-range (z mode)")
      ->check(CLI::IsMember({"f32", "u16", "u24"}))
      ->capture_default_str();
  sub->add_option("--depth-range", f.depth_range, "near,far: the depth range u16/u24 quantise")
      ->expected(2)
      ->delimiter(',');
  sub->add_flag("--opaque", f.opaque,
                "z mode: every fragment is opaque, so colour travels without alpha");
  sub->add_flag("--interleave", f.interleave,
                "Deal image rows round-robin over ranks so clustered active pixels balance");
  add_threads_option(sub, f.threads);
  sub->add_option("--timeout", f.timeout,
                  "Seconds a rank waits for a stalled peer before it reports what it waited for "
                  "and the job ends with exit status 1 (0: wait forever; default NUMACOMP_TIMEOUT, "
                  "else 120)");
  sub->add_option("--sanitize", f.sanitize,
                  "NaN/infinite colour in an input: off (an error), zero (replace values), empty "
                  "(drop the pixel)")
      ->check(CLI::IsMember({"off", "zero", "empty"}))
      ->capture_default_str();
  sub->add_flag("--locality", f.locality,
                "Order ranks by the machine's PCIe/NVLink tree (z mode) and choose k bottom-up, so "
                "the rounds that move the most pixels stay under one switch (see numacomp topo)");
  sub->add_option("--topology", f.topology,
                  "With --locality: plan for this hwloc XML machine instead of the one running");
  sub->add_option(
         "--device", f.device,
         "cpu; gpu: the device engine on images in GPU memory (z, over or depth, dense), or the "
         "CPU, saying why, where a rank has no usable GPU; auto: the GPU where every rank "
         "has one and no flag needs the CPU, else the CPU")
      ->check(CLI::IsMember({"cpu", "gpu", "auto"}))
      ->capture_default_str();
  sub->add_option("--one-pass", f.one_pass,
                  "On the GPU, where the ranks share one device: on, the root composites every "
                  "rank's pixels in one pass; off, the ranks run the plan's rounds (the same "
                  "result, byte for byte)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
}

// The first flag the GPU path (resolve_device in collectives/compositor.hpp) cannot honour, ""
// if none.
inline std::string gpu_unsupported_flag(const CompositeFlags& f) {
  if (!f.wire_color.empty() && f.wire_color != f.precision) return "--wire-color " + f.wire_color;
  if (f.wire_depth != "f32") return "--wire-depth " + f.wire_depth;
  if (f.opaque) return "--opaque";
  if (f.interleave) return "--interleave";
  if (f.locality) return "--locality";
  if (!f.topology.empty()) return "--topology";
  return "";
}

// Turns the flags into CompositeOptions (mode set by the caller). Collective: every rank throws the
// same CollectiveError for a bad flag, before any file is touched. The root also checks that the
// given output files can be created.
inline CompositeOptions resolve_composite_flags(MPI_Comm comm, const CompositeFlags& f,
                                                const std::vector<std::string>& root_outputs) {
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  CompositeOptions o;
  agree(comm, [&] {
    o.strategy = Strategy::parse(f.strategy);
    resolve_k(o.strategy, ranks);  // an invalid k-vector for this P is reported now
    o.precision = parse_color_format(f.precision);
    if (!f.order.empty()) o.order = parse_order(f.order, ranks);
    if (f.root < 0 || f.root >= ranks)
      throw Error("--root " + std::to_string(f.root) + " is not a rank of this job (0.." +
                  std::to_string(ranks - 1) + ")");
    o.root = f.root;
    o.transport = f.transport;
    o.encoding = parse_encoding(f.encoding.empty() ? "sparse" : f.encoding);
    if (!f.wire_color.empty()) o.wire_color = parse_color_format(f.wire_color);
    o.wire_depth = parse_depth_wire(f.wire_depth);
    if (!f.depth_range.empty()) {
      o.depth_near = f.depth_range[0];
      o.depth_far = f.depth_range[1];
    }
    o.opaque = f.opaque;
    o.interleave = f.interleave;
    o.sanitize = parse_sanitize(f.sanitize);
    o.threads = f.threads;
    o.one_pass = f.one_pass != "off";
    o.locality = f.locality || !f.topology.empty();
    o.topology_file = f.topology;
    if (f.transport == "cuda" && f.device == "cpu")
      throw Error("--transport cuda is for images in GPU memory: add --device gpu or auto");
    if (const std::string flag = gpu_unsupported_flag(f); f.device == "gpu" && !flag.empty())
      throw Error("--device gpu cannot honour " + flag +
                  ": the device engine composites z, over or depth mode at the working precision, "
                  "without --opaque, --interleave or --locality (use --device auto or cpu)");
    // auto: what the GPU path cannot honour runs on the CPU, silently.
    o.device = gpu_unsupported_flag(f).empty() ? parse_device(f.device) : Device::cpu;
    if (rank == o.root) {
      for (const std::string& out : root_outputs)
        if (!out.empty()) check_output_path(out, "output");
      if (!f.stats.empty()) check_output_path(f.stats, "--stats");
    }
  });
  return o;
}

// The frames loop: runs `frame` (one collective composite) `frames` times and reduces each
// frame's statistics over ranks.
inline FrameSeries composite_frames(MPI_Comm comm, int frames,
                                    const std::function<FrameStats()>& frame) {
  FrameSeries series;
  for (int f = 0; f < frames; ++f) {
    // Start every frame together, so a rank that arrives late does not charge its lateness to
    // the others' composite time.
    {
      const watchdog::Step step("waiting for every rank at the start of a frame");
      MPI_Barrier(comm);
    }
    const FrameStats local = frame();
    const watchdog::Step step("collecting the frame's statistics from every rank");
    series.add(reduce_stats(comm, local));
  }
  return series;
}

// The Compositor `numacomp composite` and `render` composite with (--device, in `o.device`): on
// a GPU the ranks first bind one each (select_device), the encoding is dense unless --encoding says
// otherwise (the commands' default, sparse, is the CPU's), and the input is checked or sanitised
// on the host before its one upload (composite_host_frames), so the GPU Compositor gets sanitize
// off.
inline std::unique_ptr<Compositor> make_frame_compositor(MPI_Comm comm, std::int64_t width,
                                                         std::int64_t height, CompositeOptions o,
                                                         const CompositeFlags& f) {
  Config env = Config::environment();
  if (f.timeout >= 0) {
    env.timeout_s = f.timeout > 0 ? f.timeout : 1e9;
    watchdog::set_timeout(f.timeout);
  }
#ifdef NUMACOMP_HAVE_CUDA
  if (o.device != Device::cpu) {
    select_device(comm);
    CompositeOptions g = o;
    if (f.encoding.empty()) g.encoding = Encoding::dense;
    g.sanitize = Sanitize::off;
    if (resolve_device(comm, g) == Device::gpu) o = g;
  }
#else
  (void)f;
#endif
  return std::make_unique<Compositor>(comm, width, height, o, env);
}

// For summaries: "device gpu", "device cpu" or "device cpu (gpu unavailable: <why>)".
inline std::string device_summary(const Compositor& comp) {
  return "device " + std::string(to_string(comp.device())) +
         (comp.device_note().empty() ? "" : " (" + comp.device_note() + ")") +
         (comp.one_pass() ? ", one pass on the root" : "");
}

// Collective: composites `input` (host memory, never modified; pixels outside `valid` empty)
// `frames` times into `output` (host memory, the root's; ignored elsewhere). On the GPU the input
// is first checked or sanitised (`sanitize`) on the host, as the CPU Compositor would, and
// uploaded once, full-size.
inline FrameSeries composite_host_frames(Compositor& comp, const ConstImageView& input,
                                         const ImageView& output, int frames, const Rect& valid,
                                         Sanitize sanitize) {
  std::function<FrameStats()> frame = [&] { return comp.composite(input, output, valid); };
#ifdef NUMACOMP_HAVE_CUDA
  DeviceImage dev;
  if (comp.device() == Device::gpu) {
    agree(comp.comm(), [&] {
      Image scratch;
      ConstImageView in = input;
      // Depth mode reads no colour, so none is checked (as in the CPU Compositor).
      if (comp.options().mode != Mode::depth) {
        if (sanitize == Sanitize::off)
          require_finite(input, comp.options().precision, valid);
        else
          in = sanitized_input(input, comp.options().precision, sanitize, valid, scratch);
      }
      dev = DeviceImage(in.desc());
      dev.upload(in);
    });
    frame = [&] { return comp.composite(dev, output); };
  }
#else
  (void)sanitize;
#endif
  return composite_frames(comp.comm(), frames, frame);
}

// The statistics every compositing command writes (see docs/CLI.md, `--stats`).
inline nlohmann::json stats_json(const Compositor& comp, const FrameSeries& s, std::int64_t width,
                                 std::int64_t height) {
  const CompositeOptions& o = comp.options();
  nlohmann::json j;
  j["ranks"] = comp.plan().ranks;
  j["width"] = width;
  j["height"] = height;
  j["mode"] = std::string(to_string(o.mode));
  j["strategy"] = o.strategy.to_string();
  j["k"] = comp.plan().k;
  j["order"] = comp.plan().order;
  j["root"] = o.root;
  j["precision"] = std::string(to_string(o.precision));
  j["transport"] = std::string(comp.transport_name());
  j["encoding"] = std::string(to_string(o.encoding));
  j["wire_color"] = std::string(to_string(o.wire_color.value_or(o.precision)));
  j["wire_depth"] = std::string(to_string(o.wire_depth));
  j["frames"] = s.frames();
  j["composite_ms"] = s.composite_median();
  j["gather_ms"] = s.gather_median();
  j["bytes_sent"] = s.bytes_per_frame();
  j["composite_ms_per_frame"] = s.composite_ms;
  j["gather_ms_per_frame"] = s.gather_ms;
  j["device"] = std::string(to_string(comp.device()));
  j["one_pass"] = comp.one_pass();
  return j;
}

}  // namespace numacomp::apps
