// `numacomp render`: the demo's main job, a small sort-last renderer on the CPU. Every rank builds
// the same scene (apps/scene.hpp), renders only its share into a partial image, and the ranks
// composite the partial images with the Compositor. The root writes the result and checks it
// against the serial float64 reference_composite of every rank's partial image. --device gpu or
// auto composites on the GPU (apps/options.hpp, make_frame_compositor), and each rank then draws
// its part with a CUDA kernel straight into the GPU Compositor's framebuffer (apps/render_gpu.hpp)
// with the CPU renderer's shading (apps/scene_pixels.hpp).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "apps/commands.hpp"
#include "apps/options.hpp"
#ifdef NUMACOMP_HAVE_CUDA
#include "apps/render_gpu.hpp"
#include "collectives/cuda/device.hpp"
#endif
#include "apps/scene.hpp"
#include "apps/stats.hpp"
#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/image_io.hpp"
#include "runtime/reference.hpp"

namespace numacomp::apps {

namespace {

struct Options {
  std::int64_t width = 512, height = 512;
  std::string out = "out";
  int objects = 0;
  std::uint32_t seed = 1;
  bool parts = false, parts_only = false, no_check = false;
  CompositeFlags flags;
};

double now_ms() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Brings every rank's partial image to the root (colour, then depth). Collective.
std::vector<Image> gather_parts(MPI_Comm comm, int root, const Image& part) {
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  const ImageDesc d = part.desc();
  const std::int64_t floats = d.pixels() * 4;
  std::vector<Image> parts;
  if (rank == root) parts.assign(static_cast<std::size_t>(ranks), Image(d));
  // Point to point, one rank at a time, so the root never needs a second copy of every image.
  for (int r = 0; r < ranks; ++r) {
    for (int plane = 0; plane < (d.depth ? 2 : 1); ++plane) {
      const int count = static_cast<int>(plane == 0 ? floats : d.pixels());
      if (r == root && rank == root) {
        Image& dst = parts[static_cast<std::size_t>(r)];
        dst = part;
        break;
      }
      if (rank == r) {
        const void* src = plane == 0 ? static_cast<const void*>(part.view().color())
                                     : static_cast<const void*>(part.view().depth());
        MPI_Send(src, count, MPI_FLOAT, root, plane, comm);
      } else if (rank == root) {
        ImageView v = parts[static_cast<std::size_t>(r)].view();
        void* dst = plane == 0 ? static_cast<void*>(v.color()) : static_cast<void*>(v.depth());
        MPI_Recv(dst, count, MPI_FLOAT, r, plane, comm, MPI_STATUS_IGNORE);
      }
    }
  }
  return parts;
}

// The check's pass mark. z mode moves pixels without arithmetic, so it must be bit-exact. over
// mode rounds differently from the reference's front-to-back double sum (the engine groups the
// blends as a tree and rounds each to the working format), so its error grows with the number of
// blends; 4 P units in the last place is far above that growth for the P this demo runs and far
// below what a wrong order or a lost piece gives (hundreds to millions of units).
bool check_passes(Mode mode, const ErrorStats& e, ColorFormat precision, int ranks) {
  // (The result is float; an rgba8 value v is float(v / 255), within 2^-25 of the exact v / 255.)
  if (mode == Mode::z) return e.max_abs <= std::ldexp(1.0, -24) && e.depth_mismatches == 0;
  return e.max_abs <= 4.0 * ranks * unit_in_last_place(precision);
}

int run(const Options& opt) {
  MPI_Comm comm = MPI_COMM_WORLD;
  const int rank = comm_rank(comm), ranks = comm_size(comm);
  namespace fs = std::filesystem;
  const fs::path out(opt.out);
  const bool write_parts = opt.parts || opt.parts_only;

  CompositeOptions co = resolve_composite_flags(comm, opt.flags, {});
  co.mode = opt.flags.mode.empty() ? Mode::z : parse_mode(opt.flags.mode);
  Scene scene;
  agree(comm, [&] {
    if (co.mode == Mode::depth)
      throw Error("numacomp render draws z or over scenes, not depth only");
    if (opt.width <= 0 || opt.height <= 0)
      throw Error("--width and --height must be positive, got " + std::to_string(opt.width) + "x" +
                  std::to_string(opt.height));
    if (opt.width * opt.height * 4 > INT32_MAX)
      throw Error("image too large for the renderer's checks (at most 2^29 pixels)");
    if (write_parts && !have_exr())
      throw Error("--parts writes EXR files, but numacomp was built without OpenEXR");
    scene = make_scene(co.mode, opt.objects, opt.seed);
    if (rank == co.root) fs::create_directories(write_parts ? out / "parts" : out);
  });

  const std::string part_path =
      (out / "parts" / ("part-" + std::to_string(rank) + ".exr")).string();
  // --parts-only renders on the CPU and stops before any compositing.
  if (opt.parts_only) {
    const Image part = render_part(scene, opt.width, opt.height, rank, ranks, co.order);
    agree(comm, [&] { write_exr(part_path, part, false); });
    if (rank == co.root)
      std::printf("numacomp render: %d ranks wrote %s (%lldx%lld, %s, %s mode)\n", ranks,
                  (out / "parts" / "part-{rank}.exr").string().c_str(),
                  static_cast<long long>(opt.width), static_cast<long long>(opt.height),
                  scene.describe().c_str(), std::string(to_string(co.mode)).c_str());
    return 0;
  }

  // On the CPU the result lands in the Compositor's lent result buffer, into which the mapped
  // ranks write their parts themselves (a GPU Compositor has none: `--device auto` would fall
  // back to the CPU for it).
  if (co.device == Device::cpu && co.gather) co.lend_result = true;
  const std::unique_ptr<Compositor> engine =
      make_frame_compositor(comm, opt.width, opt.height, co, opt.flags);
  Compositor& comp = *engine;

  // On the GPU each rank draws its part with a CUDA kernel straight into the Compositor's lent
  // framebuffer (device memory) every frame: no host copy or upload of a partial image on the way
  // to the composite. Its part reaches the host only for the check and --parts, drawn once more
  // into an image of its own.
  Image part;
#ifdef NUMACOMP_HAVE_CUDA
  const bool check_or_parts = !opt.no_check || write_parts;
  std::unique_ptr<GpuRenderer> gpu;
  const bool gpu_draw = comp.device() == Device::gpu && !comp.options().interleave;
#else
  const bool gpu_draw = false;
#endif
  double render_ms = 0;
  if (!gpu_draw) {
    const double t0 = now_ms();
    part = render_part(scene, opt.width, opt.height, rank, ranks, co.order);
    render_ms = now_ms() - t0;
  }
#ifdef NUMACOMP_HAVE_CUDA
  if (gpu_draw) {
    // The render time is the first drawing alone (draw() returns once the kernels are done), not
    // the renderer's setup or the copy of the part to the host.
    agree(comm, [&] {
      gpu = std::make_unique<GpuRenderer>(scene, rank, ranks, co.order);
      const ImageDesc d{opt.width, opt.height, ColorFormat::rgba32f, co.mode == Mode::z};
      DeviceImage drawn;
      if (check_or_parts) drawn = DeviceImage(d);
      const double t0 = now_ms();
      gpu->draw(check_or_parts ? drawn.view() : comp.framebuffer());
      render_ms = now_ms() - t0;
      if (!check_or_parts) return;
      part = Image(d);
      drawn.download(part.view());
    });
  }
#endif
  MPI_Allreduce(MPI_IN_PLACE, &render_ms, 1, MPI_DOUBLE, MPI_MAX, comm);

  if (write_parts) agree(comm, [&] { write_exr(part_path, part, false); });

  Image result;
  if (rank == co.root)
    result = Image(ImageDesc{opt.width, opt.height, ColorFormat::rgba32f, co.mode == Mode::z});
  const Rect whole = Rect::full(opt.width, opt.height);
  FrameSeries series;
  if (comp.device() == Device::cpu && !comp.options().interleave) {
    // The renderer's last pass writes its part into the Compositor's lent framebuffer (memory
    // the peers read in place) before every frame, so compositing starts without copying it.
    const ImageView fb = comp.framebuffer();
    const ImageView out = rank != co.root  ? ImageView{}
                          : co.lend_result ? comp.result_buffer()
                                           : result.view();
    series = composite_frames(comm, opt.flags.frames, [&] {
      convert(part, fb);
      return comp.composite(fb, out, whole);
    });
    if (rank == co.root && co.lend_result) convert(comp.result_buffer(), result.view());
#ifdef NUMACOMP_HAVE_CUDA
  } else if (gpu_draw) {
    const ImageView fb = comp.framebuffer();
    const ImageView out = rank == co.root ? result.view() : ImageView{};
    // With the sparse encoding the renderer also flags the tiles it leaves empty.
    TileMask tiles;
    if (comp.options().encoding == Encoding::sparse) tiles = comp.framebuffer_tiles();
    series = composite_frames(comm, opt.flags.frames, [&] {
      gpu->draw(fb, tiles.flags ? &tiles : nullptr);
      return comp.composite(fb, out);
    });
#endif
  } else {
    series = composite_host_frames(comp, part, rank == co.root ? result.view() : ImageView{},
                                   opt.flags.frames, whole, co.sanitize);
  }

  ErrorStats err;
  double err_ulp = 0;  // max_abs in units of the precision (compare() uses the output's, float)
  bool passed = true;
  if (!opt.no_check) {
    std::vector<Image> parts = gather_parts(comm, co.root, part);
    if (rank == co.root) {
      std::vector<ConstImageView> views(parts.begin(), parts.end());
      err = compare(result, reference_composite(views, co.mode, comp.plan().order, co.precision));
      err_ulp = err.max_abs / unit_in_last_place(co.precision);
      passed = check_passes(co.mode, err, co.precision, ranks);
    }
  }

  const std::string exr_path = (out / "result.exr").string(),
                    png_path = (out / "result.png").string();
  const std::string stats_path =
      opt.flags.stats.empty() ? (out / "stats.json").string() : opt.flags.stats;
  agree(comm, [&] {
    if (rank != co.root) return;
    if (have_exr()) write_exr(exr_path, result, co.precision == ColorFormat::rgba16f);
    if (have_png()) write_png(png_path, result, true, {0.07f, 0.08f, 0.11f, 1.0f});
    nlohmann::json j = stats_json(comp, series, opt.width, opt.height);
    j["scene"] = scene.describe();
    j["render_ms"] = render_ms;
    if (!opt.no_check) {
      j["check"] = {{"max_abs_error", err.max_abs},
                    {"max_ulp", err_ulp},
                    {"rmse", err.rmse},
                    {"depth_mismatches", err.depth_mismatches},
                    {"passed", passed}};
    }
    write_json_atomically(stats_path, j);
  });

  if (rank == co.root) {
    std::printf("numacomp render: %d ranks, %lldx%lld, %s mode, %s\n", ranks,
                static_cast<long long>(opt.width), static_cast<long long>(opt.height),
                std::string(to_string(co.mode)).c_str(), scene.describe().c_str());
    std::printf("  strategy %s: k=%s (%s), precision %s, transport %s, %s\n",
                co.strategy.to_string().c_str(), plan_label(comp.plan()).c_str(),
                k_description(comp.plan()).c_str(), std::string(to_string(co.precision)).c_str(),
                std::string(comp.transport_name()).c_str(), device_summary(comp).c_str());
    std::printf(
        "  render %.1f ms, composite %.3f ms, gather %.3f ms (max over ranks; median of %zu "
        "frame(s))\n",
        render_ms, series.composite_median(), series.gather_median(), series.frames());
    std::printf("  bytes sent %llu per frame (all ranks)\n",
                static_cast<unsigned long long>(series.bytes_per_frame()));
    if (opt.no_check) {
      std::printf("  check against reference_composite: off\n");
    } else {
      std::printf("  check against reference_composite: max abs error %.3g (%.3g ulp of %s)",
                  err.max_abs, err_ulp, std::string(to_string(co.precision)).c_str());
      if (co.mode == Mode::z)
        std::printf(", %lld depth mismatches", static_cast<long long>(err.depth_mismatches));
      std::printf(": %s\n", passed ? "ok" : "FAILED");
    }
    std::printf("  wrote %s%s%s\n", have_exr() ? (exr_path + ", ").c_str() : "",
                have_png() ? (png_path + ", ").c_str() : "", stats_path.c_str());
    std::fflush(stdout);
  }

  int ok = passed ? 1 : 0;
  MPI_Bcast(&ok, 1, MPI_INT, co.root, comm);
  if (!ok)
    throw CollectiveError(
        "the composited image differs from reference_composite beyond the "
        "tolerance (see the summary above)");
  return 0;
}

}  // namespace

Command register_render(CLI::App& app) {
  auto opt = std::make_shared<Options>();
  // A few frames by default, so the times shown are not just the first frame's (which pays for
  // first-touch page faults in the transport's buffers).
  opt->flags.frames = 5;
  CLI::App* sub = app.add_subcommand(
      "render",
      "Sort-last demo: each rank renders its share of a scene, the ranks composite, the root "
      "writes <out>/result.png (and result.exr, stats.json) and checks it against the reference");
  sub->add_option("--width", opt->width, "Image width")->capture_default_str();
  sub->add_option("--height", opt->height, "Image height")->capture_default_str();
  sub->add_option("--out", opt->out, "Output directory")->capture_default_str();
  sub->add_option("--objects", opt->objects,
                  "Spheres (z mode) or blobs (over mode); 0 = default (40 spheres, 14 blobs)")
      ->capture_default_str();
  sub->add_option("--seed", opt->seed, "Scene seed")->capture_default_str();
  sub->add_flag("--parts", opt->parts,
                "Also write each rank's partial image to <out>/parts/part-{rank}.exr");
  sub->add_flag("--parts-only", opt->parts_only,
                "Write the partial images and stop (no compositing)");
  sub->add_flag("--no-check", opt->no_check, "Skip the comparison with reference_composite");
  add_composite_flags(sub, opt->flags,
                      "z: opaque spheres, depth test; over: translucent volume in depth slabs, one "
                      "per rank, blended front to back in --order");
  sub->get_option("--stats")->description("Statistics JSON (default <out>/stats.json)");
  return [opt] { return run(*opt); };
}

}  // namespace numacomp::apps
