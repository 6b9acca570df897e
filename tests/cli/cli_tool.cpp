// Helper of the end-to-end tests of `numacomp composite` (tests/cli.cmake). Serial, no MPI.
//
//   cli_tool gen --dir D --ranks P --width W --height H --mode z|over [--seed S] [--with-z]
//                [--missing R] [--bad-display R]
//     writes D/part-<r>.exr for every rank r (except --missing), exercising what the reader must
//     handle: the display window does not start at (0,0); rank r % 3 == 0 has data window =
//     display window with float channels, r % 3 == 1 a data window inside the display window with
//     half colour, r % 3 == 2 a data window hanging over the display window's edges. z-mode depths
//     are multiples of 1/8 so that ranks tie and the visibility-order tie rule is exercised; some
//     pixels are empty. --bad-display R gives rank R a display window one pixel wider.
//
//   cli_tool check --result F --mode z|over|depth --precision p [--order o] [--tolerance-ulp T]
//   PARTS...
//     reads the parts and the result, composites the parts with reference_composite, and fails
//     unless the result matches: z and depth mode bit-exact in colour and depth (depth mode: empty
//     colour), over mode within T units in the last place of the precision. Also checks the
//     result's size and that it has Z exactly in z and depth mode.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/error.hpp"
#include "runtime/image_io.hpp"
#include "runtime/reference.hpp"

#if NUMACOMP_HAVE_OPENEXR
#include <Imath/half.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#endif

namespace {

using numacomp::Error;

struct Args {
  std::map<std::string, std::string> opts;
  std::vector<std::string> positional;
  std::string get(const std::string& k, const std::string& def = "") const {
    auto it = opts.find(k);
    return it == opts.end() ? def : it->second;
  }
  long num(const std::string& k, long def) const {
    const std::string v = get(k);
    return v.empty() ? def : std::stol(v);
  }
};

Args parse(int argc, char** argv, int first) {
  Args a;
  for (int i = first; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--with-z") {
      a.opts.insert_or_assign(s, std::string(1, '1'));  // a flag without a value
    } else if (s.rfind("--", 0) == 0) {
      if (i + 1 >= argc) throw Error(s + ": option needs a value");
      a.opts[s] = argv[++i];
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

#if NUMACOMP_HAVE_OPENEXR

std::uint64_t mix(std::uint64_t x) {  // splitmix64 finaliser
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
double u01(std::uint64_t seed, std::uint64_t r, std::uint64_t i, std::uint64_t c) {
  return static_cast<double>(mix(seed ^ mix(r * 1000003 + mix(i * 8 + c))) >> 11) * 0x1.0p-53;
}

void write_part(const std::string& path, Imath::Box2i display, Imath::Box2i data, bool half_color,
                bool with_z, bool z_mode, std::uint64_t seed, int rank) {
  Imf::Header header(display, data);
  const int dw = data.max.x - data.min.x + 1, dh = data.max.y - data.min.y + 1;
  const auto n = static_cast<std::size_t>(dw) * static_cast<std::size_t>(dh);
  std::vector<float> f[5];
  std::vector<Imath::half> h[4];
  for (auto& v : f) v.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double kind = u01(seed, rank, i, 7);
    float a, z;
    if (kind < 0.2) {  // empty
      a = 0;
      z = std::numeric_limits<float>::infinity();
    } else {
      a = z_mode ? (kind < 0.9 ? 1.0f : static_cast<float>(0.5 + 0.5 * u01(seed, rank, i, 3)))
                 : static_cast<float>(0.1 + 0.9 * u01(seed, rank, i, 3));
      z = static_cast<float>(std::floor(u01(seed, rank, i, 4) * 16) / 8 + 1);  // ties across ranks
    }
    for (int c = 0; c < 3; ++c) f[c][i] = a * static_cast<float>(u01(seed, rank, i, c));
    f[3][i] = a;
    f[4][i] = z;
  }
  Imf::FrameBuffer fb;
  const char* names[4] = {"R", "G", "B", "A"};
  for (int c = 0; c < 4; ++c) {
    if (half_color) {
      h[c].resize(n);
      for (std::size_t i = 0; i < n; ++i) h[c][i] = Imath::half(f[c][i]);
      header.channels().insert(names[c], Imf::Channel(Imf::HALF));
      fb.insert(names[c], Imf::Slice::Make(Imf::HALF, h[c].data(), data));
    } else {
      header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
      fb.insert(names[c], Imf::Slice::Make(Imf::FLOAT, f[c].data(), data));
    }
  }
  if (with_z) {
    header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
    fb.insert("Z", Imf::Slice::Make(Imf::FLOAT, f[4].data(), data));
  }
  Imf::OutputFile file(path.c_str(), header);
  file.setFrameBuffer(fb);
  file.writePixels(dh);
}

int gen(const Args& a) {
  const std::string dir = a.get("--dir");
  const int ranks = static_cast<int>(a.num("--ranks", 0));
  const int w = static_cast<int>(a.num("--width", 0)), h = static_cast<int>(a.num("--height", 0));
  const std::string mode = a.get("--mode", "z");
  const auto seed = static_cast<std::uint64_t>(a.num("--seed", 1));
  const long missing = a.num("--missing", -1), bad = a.num("--bad-display", -1);
  if (dir.empty() || ranks < 1 || w < 4 || h < 4)
    throw Error("gen needs --dir, --ranks, --width >= 4, --height >= 4");
  const bool z_mode = mode == "z";
  const bool with_z = z_mode || a.get("--with-z") == "1";
  const Imath::V2i origin(3, -2);  // display windows need not start at (0,0)
  for (int r = 0; r < ranks; ++r) {
    if (r == missing) continue;
    Imath::Box2i display(origin, origin + Imath::V2i(w - 1 + (r == bad ? 1 : 0), h - 1));
    Imath::Box2i data = display;
    bool half_color = false;
    if (r % 3 == 1) {  // inside
      data = Imath::Box2i(origin + Imath::V2i(1, 2), origin + Imath::V2i(w - 3, h - 2));
      half_color = true;
    } else if (r % 3 == 2) {  // over the top-left and bottom-right edges
      data = Imath::Box2i(origin + Imath::V2i(-2, -3), origin + Imath::V2i(w / 2, h + 1));
    }
    write_part(dir + "/part-" + std::to_string(r) + ".exr", display, data, half_color, with_z,
               z_mode, seed, r);
  }
  return 0;
}

int check(const Args& a) {
  const std::string result_path = a.get("--result");
  const numacomp::Mode mode = numacomp::parse_mode(a.get("--mode", "z"));
  const numacomp::ColorFormat precision =
      numacomp::parse_color_format(a.get("--precision", "rgba32f"));
  const double tol_ulp = std::stod(a.get("--tolerance-ulp", "0"));
  if (result_path.empty() || a.positional.empty())
    throw Error("check needs --result and the parts");
  const int ranks = static_cast<int>(a.positional.size());
  const std::vector<int> order = a.get("--order").empty()
                                     ? numacomp::identity_order(ranks)
                                     : numacomp::parse_order(a.get("--order"), ranks);

  // z and depth mode select fragments by depth (exact results); over mode blends (a tolerance).
  const bool selects = mode != numacomp::Mode::over;
  std::vector<numacomp::ExrFile> parts;
  for (const std::string& p : a.positional) parts.push_back(numacomp::read_exr(p));
  std::vector<numacomp::ConstImageView> views;
  for (const auto& p : parts) {
    numacomp::ImageDesc d = p.image.desc();
    d.depth = selects;  // over mode: a Z channel in the inputs plays no part
    views.emplace_back(d, p.image.view().color(), d.depth ? p.image.view().depth() : nullptr);
  }
  const numacomp::ReferenceImage ref = numacomp::reference_composite(views, mode, order, precision);
  const numacomp::ExrFile result = numacomp::read_exr(result_path);
  const auto& rd = result.image.desc();
  if (rd.width != ref.width || rd.height != ref.height) {
    std::fprintf(stderr, "result is %lldx%lld, the parts' display window %lldx%lld\n",
                 static_cast<long long>(rd.width), static_cast<long long>(rd.height),
                 static_cast<long long>(ref.width), static_cast<long long>(ref.height));
    return 1;
  }
  if (result.has_depth != selects) {
    std::fprintf(stderr, "result %s a Z channel in %s mode\n", result.has_depth ? "has" : "lacks",
                 std::string(numacomp::to_string(mode)).c_str());
    return 1;
  }
  if (result.data_x != 0 || result.data_y != 0 || result.data_width != rd.width ||
      result.data_height != rd.height) {
    std::fprintf(stderr, "result's data window is not its display window\n");
    return 1;
  }
  const numacomp::ErrorStats e = numacomp::compare(result.image, ref);
  // compare() counts units of the result's format (float here); the pass mark is in units of the
  // precision the ranks composited in.
  const double ulp = e.max_abs / numacomp::unit_in_last_place(precision);
  std::printf(
      "%d parts, %s, %s: max abs %.3g (%.3g ulp, tolerance %.3g ulp), rmse %.3g, %lld depth "
      "mismatches\n",
      ranks, a.get("--mode", "z").c_str(), a.get("--precision", "rgba32f").c_str(), e.max_abs, ulp,
      selects ? 0.0 : tol_ulp, e.rmse, static_cast<long long>(e.depth_mismatches));
  // z mode selects fragments, so the result must be the reference's winners exactly; the file
  // holds them as float, so an rgba8 value v arrives as float(v / 255), within 2^-25 of the exact
  // v / 255 the reference holds. Anything beyond half a float ulp at 1 is a different fragment.
  // Depth mode: the same for depth, and the colour must be empty as the reference's.
  const bool ok =
      selects ? (e.max_abs <= std::ldexp(1.0, -24) && e.depth_mismatches == 0) : ulp <= tol_ulp;
  if (!ok) std::fprintf(stderr, "FAILED: the result differs from reference_composite\n");
  return ok ? 0 : 1;
}

#endif

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) throw Error("usage: cli_tool gen|check ...");
    const std::string cmd = argv[1];
    const Args a = parse(argc, argv, 2);
#if NUMACOMP_HAVE_OPENEXR
    if (cmd == "gen") return gen(a);
    if (cmd == "check") return check(a);
#endif
    throw Error("unknown or unavailable command " + cmd);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cli_tool: %s\n", e.what());
    return 2;
  }
}
