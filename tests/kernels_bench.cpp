// Scalar against vectorised range kernels (runtime/kernels.hpp), one thread, out of cache:
//   build/tests/kernels_bench [pixels (default 4M)] [runs (default 9)]
// Prints the median time of each and the ratio scalar / vectorised. Not a test: the numbers
// decide which kernels the public entry points vectorise (operators.cpp, image.cpp).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <vector>

#include "runtime/image.hpp"
#include "runtime/kernels.hpp"
#include "test_util.hpp"

namespace {

using namespace numacomp;

double median_ms(int runs, const std::function<void()>& f) {
  std::vector<double> t;
  f();  // warm: page faults, dispatch
  for (int r = 0; r < runs; ++r) {
    const auto a = std::chrono::steady_clock::now();
    f();
    const auto b = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::milli>(b - a).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

void report(const char* name, int runs, const std::function<void()>& scalar_f,
            const std::function<void()>& simd_f) {
  const double s = median_ms(runs, scalar_f), v = median_ms(runs, simd_f);
  std::printf("%-22s scalar %8.2f ms  simd %8.2f ms  scalar/simd %5.2f\n", name, s, v, s / v);
}

}  // namespace

int main(int argc, char** argv) {
  const std::int64_t n = argc > 1 ? std::atoll(argv[1]) : std::int64_t{4} << 20;
  const int runs = argc > 2 ? std::atoi(argv[2]) : 9;
  const auto un = static_cast<std::size_t>(n);
  numacomp::test::Rng rng(1);
  std::vector<float> zf(un), zb(un), zo(un);
  for (std::size_t i = 0; i < un; ++i) {
    zf[i] = static_cast<float>(rng.uniform());
    zb[i] = static_cast<float>(rng.uniform());
  }
  // Valid premultiplied colour in every format, from one float image.
  std::vector<float> wf(4 * un), wb(4 * un);
  for (std::size_t i = 0; i < un; ++i) {
    const float af = static_cast<float>(rng.uniform()), ab = static_cast<float>(rng.uniform());
    for (int c = 0; c < 3; ++c) {
      wf[4 * i + c] = af * static_cast<float>(rng.uniform());
      wb[4 * i + c] = ab * static_cast<float>(rng.uniform());
    }
    wf[4 * i + 3] = af;
    wb[4 * i + 3] = ab;
  }
  std::printf("%lld pixels, median of %d runs, vectorised target %s\n", static_cast<long long>(n),
              runs, simd::target_name().c_str());
  const ColorFormat formats[] = {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f};
  for (const ColorFormat fmt : formats) {
    const std::size_t bytes = un * bytes_per_pixel(fmt);
    std::vector<std::byte> cf(bytes), cb(bytes), co(bytes);
    convert_pixels(ColorFormat::rgba32f, wf.data(), fmt, cf.data(), n);
    convert_pixels(ColorFormat::rgba32f, wb.data(), fmt, cb.data(), n);
    std::string name = "blend_z " + std::string(to_string(fmt));
    report(
        name.c_str(), runs,
        [&] {
          scalar::blend_z(fmt, cf.data(), zf.data(), cb.data(), zb.data(), co.data(), zo.data(), n);
        },
        [&] {
          simd::blend_z(fmt, cf.data(), zf.data(), cb.data(), zb.data(), co.data(), zo.data(), n);
        });
    name = "blend_over " + std::string(to_string(fmt));
    report(
        name.c_str(), runs, [&] { scalar::blend_over(fmt, cf.data(), cb.data(), co.data(), n); },
        [&] { simd::blend_over(fmt, cf.data(), cb.data(), co.data(), n); });
  }
  report(
      "blend_depth", runs, [&] { scalar::blend_depth(zf.data(), zb.data(), zo.data(), n); },
      [&] { simd::blend_depth(zf.data(), zb.data(), zo.data(), n); });
  const std::pair<ColorFormat, ColorFormat> pairs[] = {
      {ColorFormat::rgba8, ColorFormat::rgba32f},
      {ColorFormat::rgba32f, ColorFormat::rgba8},
      {ColorFormat::rgba16f, ColorFormat::rgba8},
      {ColorFormat::rgba8, ColorFormat::rgba16f},
  };
  for (const auto& [from, to] : pairs) {
    std::vector<std::byte> src(un * bytes_per_pixel(from)), dst(un * bytes_per_pixel(to));
    convert_pixels(ColorFormat::rgba32f, wf.data(), from, src.data(), n);
    const std::string name =
        "convert " + std::string(to_string(from)) + "->" + std::string(to_string(to));
    report(
        name.c_str(), runs, [&] { scalar::convert_pixels(from, src.data(), to, dst.data(), n); },
        [&] { simd::convert_pixels(from, src.data(), to, dst.data(), n); });
  }
  return 0;
}
