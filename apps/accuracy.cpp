#include "apps/accuracy.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <thread>

#include "apps/accuracy_plot.hpp"
#include "apps/accuracy_scenes.hpp"
#include "apps/options.hpp"
#include "apps/stats.hpp"
#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/image_io.hpp"
#include "runtime/metrics.hpp"
#include "runtime/reference.hpp"

namespace numacomp::apps {

// --- variants ------------------------------------------------------------------------------------

std::string AccuracyVariant::label() const {
  std::string s(to_string(precision));
  if (wire) s += "/wire=" + std::string(to_string(*wire));
  if (depth != DepthWire::f32) s += "/depth=" + std::string(to_string(depth));
  if (opaque) s += "/opaque";
  if (sparse) s += "/sparse";
  return s;
}

AccuracyVariant parse_accuracy_variant(std::string_view s) {
  AccuracyVariant v;
  const std::string whole(s);
  std::size_t at = 0;
  bool first = true;
  while (at <= s.size()) {
    std::size_t slash = s.find('/', at);
    if (slash == std::string_view::npos) slash = s.size();
    const std::string part(s.substr(at, slash - at));
    at = slash + 1;
    if (part.empty()) throw Error("variant '" + whole + "' has an empty part");
    if (first) {
      v.precision = parse_color_format(part);
      first = false;
    } else if (part.rfind("wire=", 0) == 0) {
      v.wire = parse_color_format(part.substr(5));
    } else if (part.rfind("depth=", 0) == 0) {
      v.depth = parse_depth_wire(part.substr(6));
    } else if (part == "opaque") {
      v.opaque = true;
    } else if (part == "sparse") {
      v.sparse = true;
    } else {
      throw Error("variant '" + whole + "': unknown part '" + part +
                  "' (expected wire=FORMAT, depth=f32|u16|u24, opaque or sparse after the "
                  "precision)");
    }
  }
  if (v.wire && bytes_per_pixel(*v.wire) > bytes_per_pixel(v.precision))
    throw Error("variant '" + whole + "': the wire format " + std::string(to_string(*v.wire)) +
                " is wider than the working precision " + std::string(to_string(v.precision)));
  if (v.wire == v.precision) v.wire.reset();  // the default, spelt out
  return v;
}

std::vector<AccuracyVariant> default_accuracy_variants(Mode mode) {
  std::vector<std::string> names = {"rgba8",
                                    "rgba16f",
                                    "rgba32f",
                                    "rgba32f/wire=rgba16f",
                                    "rgba32f/wire=rgba8",
                                    "rgba16f/wire=rgba8"};
  if (mode == Mode::z)
    for (const char* n :
         {"rgba32f/depth=u24", "rgba32f/depth=u16", "rgba8/depth=u16/opaque/sparse"})
      names.emplace_back(n);
  std::vector<AccuracyVariant> out;
  for (const std::string& n : names) out.push_back(parse_accuracy_variant(n));
  return out;
}

void add_accuracy_options(CLI::App* sub, AccuracyOptions& o, bool common) {
  if (common) {
    sub->add_option("--width", o.width, "Image width")->capture_default_str();
    sub->add_option("--height", o.height, "Image height")->capture_default_str();
    sub->add_option("--frames", o.frames, "Measured frames per variant")
        ->check(counts_from(1))
        ->capture_default_str();
    sub->add_option("--warmup", o.warmup, "Unmeasured frames per variant first")
        ->check(counts_from(0))
        ->capture_default_str();
    sub->add_option("--strategy", o.strategy,
                    "One strategy: auto, bswap, direct, root or radixk:K1,...")
        ->capture_default_str();
    sub->add_option("--transport", o.transport, "auto, mpi or shm (default: NUMACOMP_TRANSPORT)");
    sub->add_option("--root", o.root, "Rank that gathers the result")->capture_default_str();
    sub->add_option("--seed", o.seed, "Seed of the scenes")->capture_default_str();
    sub->add_option("--json", o.json, "Write the results as JSON to this file (root)");
  }
  sub->add_option("--scene", o.scenes,
                  "Comma-separated scenes: random, volume, mesh (with bench --accuracy); scale1 or "
                  "scale2, the seed paper's per-GPU active ratios 10/15/17/24% and 18/30/33/43% "
                  "(plain bench)")
      ->capture_default_str();
  sub->add_option("--variant", o.variants,
                  "Comma-separated variants PRECISION[/wire=FORMAT][/depth=u16|u24][/opaque]"
                  "[/sparse] (default: every precision and wire narrowing, and in z mode the "
                  "quantised depths)");
  sub->add_option("--plot", o.plot, "Write a PNG plot of error against time to this file (root)");
  sub->add_flag("!--no-check", o.check, "Time only: skip the float64 reference");
  sub->add_option("--memory-mib", o.memory_mib,
                  "Per-rank memory for timing a scene's variants interleaved; beyond it they run "
                  "one after another")
      ->capture_default_str();
}

namespace {

// One variant of one scene: its compositor, its copy of this rank's input in its precision, the
// root's output, and what was measured.
struct Run {
  AccuracyScene scene = AccuracyScene::random;
  AccuracyVariant variant;
  std::unique_ptr<Compositor> comp;
  Image input, output;
  std::vector<int> k;
  std::string transport;
  FrameSeries series;
  std::vector<double> total_ms;  // composite + gather (each the max over ranks) per frame
  ErrorSums total, compositing;
  bool checked = false;
  double ratio = 0;  // total time / the scene's rgba32f total time
};

// The mesh scene's depths lie in (0, 1); the quantised wire depths cover exactly that.
constexpr double kDepthNear = 0.0, kDepthFar = 1.0;

CompositeOptions options_of(const AccuracyOptions& o, Mode mode, const AccuracyVariant& v,
                            const Strategy& s) {
  CompositeOptions co;
  co.mode = mode;
  co.precision = v.precision;
  co.strategy = s;
  co.root = o.root;
  co.transport = o.transport;
  co.encoding = v.sparse ? Encoding::sparse : Encoding::dense;
  co.wire_color = v.wire;
  co.wire_depth = v.depth;
  if (v.depth != DepthWire::f32) co.depth_near = kDepthNear, co.depth_far = kDepthFar;
  co.opaque = v.opaque;
  return co;
}

// Bytes one rank holds for a run: its input, the engine's working image and receive buffers
// (about one more image for binary swap's first round), and on the root the output.
double run_bytes(const AccuracyVariant& v, Mode mode, std::int64_t pixels) {
  const double px = static_cast<double>(bytes_per_pixel(v.precision)) + (mode == Mode::z ? 4 : 0);
  return 4.0 * px * static_cast<double>(pixels);
}

void build(Run& r, MPI_Comm comm, const AccuracyOptions& o, const Strategy& s, const Image& part) {
  const Mode mode = scene_mode(r.scene);
  r.comp = std::make_unique<Compositor>(comm, o.width, o.height, options_of(o, mode, r.variant, s));
  r.k = r.comp->plan().k;
  r.transport = std::string(r.comp->transport_name());
  // The input in the variant's precision, as a renderer producing that format hands it over, so
  // the time is compositing, not converting.
  r.input = Image(ImageDesc{o.width, o.height, r.variant.precision, mode == Mode::z});
  convert(part, r.input.view());
  // The result in the narrowest format it passed through: a wider one adds no information, only
  // the rounding of widening (rgba8 -> rgba16f is not exact), which is not the wire's cost.
  if (comm_rank(comm) == o.root)
    r.output = Image(ImageDesc{o.width, o.height, r.variant.narrowest(), mode == Mode::z});
}

void release(Run& r) {
  r.comp.reset();
  r.input = Image();
  r.output = Image();
}

// Times every run, interleaved frame by frame with the first run rotating. Collective.
void time_runs(MPI_Comm comm, const std::vector<Run*>& runs, const AccuracyOptions& o) {
  const std::size_t n = runs.size();
  for (int f = 0; f < o.warmup + o.frames; ++f)
    for (std::size_t i = 0; i < n; ++i) {
      Run& r = *runs[(i + static_cast<std::size_t>(f)) % n];
      const ImageView out = r.output.desc().pixels() > 0 ? r.output.view() : ImageView{};
      MPI_Barrier(comm);  // all ranks start together
      const FrameStats s = reduce_stats(comm, r.comp->composite(r.input, out));
      if (f < o.warmup) continue;
      r.series.add(s);
      r.total_ms.push_back(s.frame_ms);
    }
}

// The root compares every run's output with the references, a band of rows at a time,
// regenerating every rank's input band. Not collective (the other ranks go on to the next scene).
void check_runs(const std::vector<Run*>& runs, const AccuracyOptions& o, int ranks) {
  if (runs.empty()) return;
  const AccuracyScene scene = runs[0]->scene;
  const Mode mode = scene_mode(scene);
  const std::int64_t band = std::max<std::int64_t>(1, (std::int64_t{1} << 18) / o.width);
  for (std::int64_t y0 = 0; y0 < o.height; y0 += band) {
    const std::int64_t y1 = std::min(o.height, y0 + band);
    std::vector<Image> parts;
    for (int r = 0; r < ranks; ++r)
      parts.push_back(render_accuracy_band(scene, o.seed, r, ranks, o.width, o.height, y0, y1));
    std::vector<ConstImageView> views;
    for (const Image& p : parts) views.push_back(p.view());
    // Truth: the float32 inputs composited in double.
    const ReferenceImage truth = reference_composite(views, mode, {}, ColorFormat::rgba32f);
    // Per (precision, narrowest): the inputs taken through the variant's formats exactly as the
    // engine takes them (rgba32f -> precision by the bench, -> narrowest on load), then in double.
    std::map<std::pair<int, int>, ReferenceImage> refs;
    for (Run* run : runs) {
      const std::pair<int, int> key{static_cast<int>(run->variant.precision),
                                    static_cast<int>(run->variant.narrowest())};
      auto it = refs.find(key);
      if (it == refs.end()) {
        std::vector<Image> q;
        for (const Image& p : parts) {
          Image c(
              ImageDesc{p.desc().width, p.desc().height, run->variant.precision, p.desc().depth});
          convert(p.view(), c.view());
          q.push_back(std::move(c));
        }
        std::vector<ConstImageView> qv;
        for (const Image& c : q) qv.push_back(c.view());
        it = refs.emplace(key, reference_composite(qv, mode, {}, run->variant.narrowest())).first;
      }
      const ConstImageView out = row_band(run->output.view(), y0, y1);
      run->total.add(out, truth);
      run->compositing.add(out, it->second);
      run->checked = true;
    }
  }
}

// "[4,2]" (apps/stats.hpp's k_to_string trips GCC 12's -Wrestrict false positive when inlined).
std::string k_text(const std::vector<int>& k) {
  std::string s = "[";
  for (std::size_t i = 0; i < k.size(); ++i) {
    if (i) s.push_back(',');
    s.append(std::to_string(k[i]));
  }
  s.push_back(']');
  return s;
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string format_bytes(double b) {
  if (b >= 1 << 20) return fmt("%.2f MiB", b / (1 << 20));
  if (b >= 1024) return fmt("%.1f KiB", b / 1024);
  return fmt("%.0f B", b);
}

nlohmann::json error_json(const ErrorStats& s, ColorFormat units) {
  nlohmann::json j;
  j["max_abs"] = s.max_abs;
  j["rmse"] = s.rmse;
  j["psnr_db"] = std::isinf(s.psnr) ? nlohmann::json(nullptr) : nlohmann::json(s.psnr);
  j["max_ulp"] = s.max_ulp;
  j["mean_ulp"] = s.mean_ulp;
  j["ulp_units"] = std::string(to_string(units));
  return j;
}

void print_table(const std::vector<Run>& runs, const AccuracyOptions& o) {
  std::printf("  %-7s %-30s %-7s %9s %9s %6s %11s %10s %10s %7s %8s %9s %9s\n", "scene", "variant",
              "k", "comp ms", "gather ms", "ratio", "sent/frame", "max|err|", "rmse", "psnr",
              "bias ulp", "comp ulp", o.check ? "z diff" : "");
  for (const Run& r : runs) {
    const std::string k = k_text(r.k);
    std::printf("  %-7s %-30s %-7s %9.3f %9.3f %6.2f %11s", std::string(to_string(r.scene)).c_str(),
                r.variant.label().c_str(), k.c_str(), r.series.composite_median(),
                r.series.gather_median(), r.ratio,
                format_bytes(static_cast<double>(r.series.bytes_per_frame())).c_str());
    if (r.checked) {
      const ColorFormat u = r.variant.narrowest();
      const ErrorStats t = r.total.stats(u), c = r.compositing.stats(u);
      // z mode: pixels whose colour differs from the reference at the same formats, i.e. whose
      // winner changed (quantised depth can merge near depths); over mode blends, so no winners.
      const std::int64_t mism = scene_mode(r.scene) == Mode::z ? r.compositing.pixels_differ : 0;
      std::printf(" %10.3g %10.3g %7s %8.3f %9.3f %9lld", t.max_abs, t.rmse,
                  std::isinf(t.psnr) ? "inf" : fmt("%.1f", t.psnr).c_str(), t.mean_ulp, c.max_ulp,
                  static_cast<long long>(mism));
    }
    std::printf("\n");
  }
}

}  // namespace

int run_accuracy_bench(MPI_Comm comm, const AccuracyOptions& o) {
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  std::vector<AccuracyScene> scenes;
  std::vector<AccuracyVariant> chosen;
  Strategy strategy;
  agree(comm, [&] {
    if (o.width <= 0 || o.height <= 0)
      throw Error("--width and --height must be positive, got " + std::to_string(o.width) + "x" +
                  std::to_string(o.height));
    if (o.frames < 1 || o.warmup < 0) throw Error("--frames must be >= 1 and --warmup >= 0");
    if (o.root < 0 || o.root >= ranks)
      throw Error("--root " + std::to_string(o.root) + " is not a rank of this job (0.." +
                  std::to_string(ranks - 1) + ")");
    strategy = Strategy::parse(o.strategy);
    resolve_k(strategy, ranks);
    for (const std::string& s : split_list(o.scenes, "--scene"))
      scenes.push_back(parse_accuracy_scene(s));
    if (scenes.empty()) throw Error("--scene: no scene given");
    for (const std::string& v : split_list(o.variants, "--variant"))
      chosen.push_back(parse_accuracy_variant(v));
#ifndef NUMACOMP_HAVE_PNG
    if (!o.plot.empty()) throw Error("--plot needs libpng, and numacomp was built without it");
#endif
    if (rank == o.root) {
      if (!o.json.empty()) check_output_path(o.json, "--json");
      if (!o.plot.empty()) check_output_path(o.plot, "--plot");
    }
  });

  std::vector<Run> runs;
  std::vector<std::string> skipped;
  // Build the list first (stable addresses), then run scene by scene.
  for (AccuracyScene sc : scenes) {
    const Mode mode = scene_mode(sc);
    const std::vector<AccuracyVariant> vs =
        chosen.empty() ? default_accuracy_variants(mode) : chosen;
    for (const AccuracyVariant& v : vs) {
      if (mode != Mode::z && v.z_only()) {
        skipped.push_back(std::string(to_string(sc)) + " " + v.label());
        continue;
      }
      Run r;
      r.scene = sc;
      r.variant = v;
      runs.push_back(std::move(r));
    }
  }

  for (AccuracyScene sc : scenes) {
    std::vector<Run*> mine;
    double bytes = 0;
    for (Run& r : runs)
      if (r.scene == sc) {
        mine.push_back(&r);
        bytes += run_bytes(r.variant, scene_mode(sc), o.width * o.height);
      }
    if (mine.empty()) continue;
    Image part;
    agree(comm, [&] { part = render_accuracy_part(sc, o.seed, rank, ranks, o.width, o.height); });
    const bool together = bytes <= o.memory_mib * 1024.0 * 1024.0;
    if (together) {
      for (Run* r : mine) build(*r, comm, o, strategy, part);
      time_runs(comm, mine, o);
      if (o.check && rank == o.root) check_runs(mine, o, ranks);
      for (Run* r : mine) release(*r);
    } else {
      for (Run* r : mine) {
        build(*r, comm, o, strategy, part);
        time_runs(comm, {r}, o);
        if (o.check && rank == o.root) check_runs({r}, o, ranks);
        release(*r);
      }
    }
    MPI_Barrier(comm);  // the root's check is not timed against the next scene's frames
  }

  if (rank != o.root) return 0;
  // Ratios against the scene's plain rgba32f variant (or its first one).
  for (AccuracyScene sc : scenes) {
    double base = 0;
    for (const Run& r : runs)
      if (r.scene == sc && (base == 0 || r.variant == AccuracyVariant{})) base = median(r.total_ms);
    for (Run& r : runs)
      if (r.scene == sc) r.ratio = base > 0 ? median(r.total_ms) / base : 0;
  }

  std::printf(
      "numacomp bench --accuracy: %d ranks, %lldx%lld, strategy %s, %d frame(s) after %d "
      "warmup, transport %s\n",
      ranks, static_cast<long long>(o.width), static_cast<long long>(o.height), o.strategy.c_str(),
      o.frames, o.warmup, runs.empty() ? "-" : runs[0].transport.c_str());
  for (AccuracyScene sc : scenes)
    std::printf("  scene %-7s %s\n", std::string(to_string(sc)).c_str(),
                scene_description(sc).c_str());
  std::printf(
      "  times: median over frames of the max over ranks; ratio: (comp + gather) / the "
      "scene's rgba32f\n");
  if (o.check)
    std::printf(
        "  errors against the float64 reference of the float32 inputs (max|err|, rmse, "
        "psnr, bias in ulp of the narrowest format); comp ulp: the compositing alone\n"
        "  (inputs rounded like the engine); z diff: z-mode pixels whose winner changed\n");
  print_table(runs, o);
  for (const std::string& s : skipped) std::printf("  skipped (z mode only): %s\n", s.c_str());
  std::fflush(stdout);

  if (!o.json.empty()) {
    nlohmann::json jr = nlohmann::json::array();
    for (const Run& r : runs) {
      nlohmann::json j;
      j["scene"] = std::string(to_string(r.scene));
      j["mode"] = std::string(to_string(scene_mode(r.scene)));
      j["variant"] = r.variant.label();
      j["precision"] = std::string(to_string(r.variant.precision));
      j["wire_color"] = std::string(to_string(r.variant.narrowest()));
      j["wire_depth"] = std::string(to_string(r.variant.depth));
      j["opaque"] = r.variant.opaque;
      j["encoding"] = r.variant.sparse ? "sparse" : "dense";
      j["k"] = r.k;
      j["transport"] = r.transport;
      j["frames"] = r.series.frames();
      j["composite_ms"] = r.series.composite_median();
      j["gather_ms"] = r.series.gather_median();
      j["total_ms"] = median(r.total_ms);
      j["ratio"] = r.ratio;
      j["bytes_sent"] = r.series.bytes_per_frame();
      j["composite_ms_per_frame"] = r.series.composite_ms;
      j["gather_ms_per_frame"] = r.series.gather_ms;
      if (r.checked) {
        const ColorFormat u = r.variant.narrowest();
        j["error"] = error_json(r.total.stats(u), u);
        j["compositing_error"] = error_json(r.compositing.stats(u), u);
        j["depth_mismatches"] = r.compositing.depth_mismatches;
        j["pixels_differ"] = r.compositing.pixels_differ;
      }
      jr.push_back(j);
    }
    nlohmann::json j{{"ranks", ranks},
                     {"width", o.width},
                     {"height", o.height},
                     {"strategy", o.strategy},
                     {"frames", o.frames},
                     {"warmup", o.warmup},
                     {"seed", o.seed},
                     {"checked", o.check},
                     {"hardware_threads", std::thread::hardware_concurrency()},
                     {"runs", jr}};
    write_json_atomically(o.json, j);
  }

  if (!o.plot.empty()) {
    std::vector<PlotPoint> pts;
    std::vector<std::string> labels;  // colour per variant label, shape per scene
    for (const Run& r : runs) {
      const std::string l = r.variant.label();
      auto it = std::find(labels.begin(), labels.end(), l);
      if (it == labels.end()) it = labels.insert(labels.end(), l);
      PlotPoint p;
      p.label = std::string(to_string(r.scene)) + " " + l;
      p.x = median(r.total_ms);
      p.y = r.checked ? r.total.stats(r.variant.narrowest()).rmse : 0;
      p.color = static_cast<int>(it - labels.begin());
      p.shape = static_cast<int>(r.scene);
      pts.push_back(p);
    }
    PlotText t;
    t.title = "numacomp bench --accuracy: " + std::to_string(ranks) + " ranks, " +
              std::to_string(o.width) + "x" + std::to_string(o.height);
    t.x_label = "time per frame, ms (composite + gather, median over frames, max over ranks)";
    t.y_label = "RMSE vs float64 reference (log)";
    t.note = "square: random, circle: volume, triangle: mesh (z). Colour: variant.";
#ifdef NUMACOMP_HAVE_PNG
    const Image img = draw_error_plot(pts, t);
    write_png(o.plot, img.view(), false);
#endif
  }
  return 0;
}

}  // namespace numacomp::apps
