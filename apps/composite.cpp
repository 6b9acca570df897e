// `numacomp composite`: every rank reads its own EXR, the ranks composite them collectively, and
// the root writes the result. Every check that can fail on some ranks only (a missing file, a
// different display window, no Z channel) is agreed on first, so all ranks report the same error
// and exit instead of leaving the others blocked in the compositor. --device gpu or auto composites
// on the GPU (apps/options.hpp, make_frame_compositor).
#include <algorithm>
#include <array>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/commands.hpp"
#include "apps/options.hpp"
#include "apps/stats.hpp"
#include "collectives/compositor.hpp"
#include "runtime/error.hpp"
#include "runtime/image_io.hpp"

namespace numacomp::apps {

namespace {

struct Options {
  std::string input, output;
  CompositeFlags flags;
};

// What each rank's file says about the picture; every rank gathers everybody's.
struct Window {
  std::int64_t width, height, x, y, has_depth;
  bool same_window(const Window& o) const {
    return width == o.width && height == o.height && x == o.x && y == o.y;
  }
  std::string to_string() const {
    return std::to_string(width) + "x" + std::to_string(height) + " at (" + std::to_string(x) +
           "," + std::to_string(y) + ")";
  }
};

static_assert(sizeof(Window) == 5 * sizeof(std::int64_t), "Window travels as 5 MPI_INT64_T");

// The mode to composite in, decided identically on every rank from everybody's windows.
Mode decide_mode(const std::string& requested, const std::vector<Window>& all,
                 const std::string& input) {
  int without_z = -1, with_z = -1;
  for (std::size_t r = 0; r < all.size(); ++r) {
    if (all[r].has_depth && with_z < 0) with_z = static_cast<int>(r);
    if (!all[r].has_depth && without_z < 0) without_z = static_cast<int>(r);
  }
  auto file = [&](int r) { return replace_rank(input, r); };
  if (requested.empty()) {
    if (without_z < 0) return Mode::z;
    if (with_z < 0) return Mode::over;
    throw CollectiveError("some inputs have a Z channel and some do not (" + file(with_z) +
                          " has one, " + file(without_z) +
                          " has none); pass --mode over to blend them in --order");
  }
  const Mode m = parse_mode(requested);
  if (m != Mode::over && without_z >= 0)
    throw CollectiveError("--mode " + std::string(to_string(m)) +
                          " needs a Z channel in every input, but " + file(without_z) + " (rank " +
                          std::to_string(without_z) + ") has none");
  return m;
}

int run(const Options& opt) {
  MPI_Comm comm = MPI_COMM_WORLD;
  const int rank = comm_rank(comm), ranks = comm_size(comm);

  CompositeOptions co = resolve_composite_flags(comm, opt.flags, {opt.output});
  agree(comm, [&] {
    if (!have_exr())
      throw Error(
          "numacomp composite reads and writes EXR files, but numacomp was built without "
          "OpenEXR");
  });

  const std::string path = replace_rank(opt.input, rank);
  ExrFile file;
  agree(comm, [&] { file = read_exr(path); });

  const Window mine{file.image.desc().width, file.image.desc().height, file.display_x,
                    file.display_y, file.has_depth ? 1 : 0};
  std::vector<Window> all(static_cast<std::size_t>(ranks));
  MPI_Allgather(&mine, 5, MPI_INT64_T, all.data(), 5, MPI_INT64_T, comm);
  for (int r = 1; r < ranks; ++r)
    if (!all[static_cast<std::size_t>(r)].same_window(all[0]))
      throw CollectiveError(
          "the inputs disagree on the display window: " + replace_rank(opt.input, 0) + " has " +
          all[0].to_string() + ", " + replace_rank(opt.input, r) + " has " +
          all[static_cast<std::size_t>(r)].to_string());
  co.mode = decide_mode(opt.flags.mode, all, opt.input);

  const std::int64_t width = all[0].width, height = all[0].height;
  const std::unique_ptr<Compositor> engine =
      make_frame_compositor(comm, width, height, co, opt.flags);
  Compositor& comp = *engine;

  // In over mode a Z channel in the files plays no part.
  ImageDesc in_desc = file.image.desc();
  in_desc.depth = co.mode != Mode::over;
  const ConstImageView input(in_desc, file.image.view().color(),
                             in_desc.depth ? file.image.view().depth() : nullptr);
  // Float output holds every precision's values exactly (rgba8's v/255 and half both widen
  // exactly); the file stores half for rgba16f.
  Image result;
  if (rank == co.root)
    result = Image(ImageDesc{width, height, ColorFormat::rgba32f, co.mode != Mode::over});
  // The EXR data window is the valid region: nothing outside it is read, sent or blended.
  // (Clipped to the display window, which the image covers.)
  const std::int64_t x0 = std::clamp<std::int64_t>(file.data_x, 0, width),
                     y0 = std::clamp<std::int64_t>(file.data_y, 0, height),
                     x1 = std::clamp<std::int64_t>(file.data_x + file.data_width, x0, width),
                     y1 = std::clamp<std::int64_t>(file.data_y + file.data_height, y0, height);
  const Rect valid{x0, y0, x1 - x0, y1 - y0};
  const FrameSeries series =
      composite_host_frames(comp, input, rank == co.root ? result.view() : ImageView{},
                            opt.flags.frames, valid, co.sanitize);

  agree(comm, [&] {
    if (rank != co.root) return;
    write_exr(opt.output, result, co.precision == ColorFormat::rgba16f);
    if (!opt.flags.stats.empty()) {
      nlohmann::json j = stats_json(comp, series, width, height);
      j["input"] = opt.input;
      j["output"] = opt.output;
      write_json_atomically(opt.flags.stats, j);
    }
  });

  if (rank == co.root) {
    std::printf(
        "numacomp composite: %d ranks, %lldx%lld, %s mode, strategy %s k=%s (%s), %s, transport "
        "%s, %s\n",
        ranks, static_cast<long long>(width), static_cast<long long>(height),
        std::string(to_string(co.mode)).c_str(), co.strategy.to_string().c_str(),
        plan_label(comp.plan()).c_str(), k_description(comp.plan()).c_str(),
        std::string(to_string(co.precision)).c_str(), std::string(comp.transport_name()).c_str(),
        device_summary(comp).c_str());
    std::printf(
        "  composite %.3f ms, gather %.3f ms (max over ranks, median of %zu frame(s)), "
        "%llu bytes sent per frame\n",
        series.composite_median(), series.gather_median(), series.frames(),
        static_cast<unsigned long long>(series.bytes_per_frame()));
    std::printf("  wrote %s%s%s\n", opt.output.c_str(), opt.flags.stats.empty() ? "" : ", ",
                opt.flags.stats.c_str());
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

Command register_composite(CLI::App& app) {
  auto opt = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "composite",
      "Composite per-rank EXR images (run under mpirun; each rank reads its own file)");
  sub->add_option(
         "--input,-i", opt->input,
         "Input EXR per rank; {rank} is replaced by the rank, e.g. 'parts/part-{rank}.exr'")
      ->required();
  sub->add_option("--output,-o", opt->output, "Result EXR, written by the root")->required();
  add_composite_flags(sub, opt->flags,
                      "z (depth test) or over (ordered blending); default: z when "
                      "every input has a Z channel, over when none has");
  return [opt] { return run(*opt); };
}

}  // namespace numacomp::apps
