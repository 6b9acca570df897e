// The demo renderer's CUDA kernel (apps/render_gpu.hpp) against the CPU renderer it shares its
// shading with: every pixel of a part drawn on the GPU into each colour format is the CPU part
// converted to that format, up to the last bits of exp and pow, which CUDA's and the C library's
// round differently. So: the same fragments (coverage), depth bit for bit (z mode: square roots and
// arithmetic only, no multiply-add contracted on either side), colour within a few units of the
// format's last place. Odd sizes, both modes, 1 and 3 ranks, a visibility order. Without a usable
// GPU the program prints why and exits with 77 (reported as skipped).
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <vector>

#include "apps/render_gpu.hpp"
#include "apps/scene.hpp"
#include "collectives/cuda/device.hpp"
#include "cuda_test_main.hpp"
#include "runtime/image.hpp"

namespace numacomp::apps {
namespace {

void check_draw(Mode mode, ColorFormat fmt, int rank, int ranks, const std::vector<int>& order,
                std::int64_t w, std::int64_t h) {
  const Scene scene = make_scene(mode, 0, 7);
  const Image cpu = render_part(scene, w, h, rank, ranks, order);
  const ImageDesc d{w, h, fmt, mode == Mode::z};
  Image want(d);
  convert(cpu, want.view());
  DeviceImage dev(d);
  GpuRenderer(scene, rank, ranks, order).draw(dev.view());
  Image got(d);
  dev.download(got.view());
  // A unit of the format's last place at 1 (the largest colour a render gives).
  const double unit = fmt == ColorFormat::rgba8     ? 1.0 / 255
                      : fmt == ColorFormat::rgba16f ? 0x1p-10
                                                    : 0x1p-23;
  std::int64_t bad = 0, covered = 0;
  for (std::int64_t i = 0; i < d.pixels(); ++i) {
    const Rgba32f a = want.get(i), b = got.get(i);
    const bool wa = a.a != 0, ga = b.a != 0;
    covered += wa;
    bool same = wa == ga;
    const float ca[4] = {a.r, a.g, a.b, a.a}, cb[4] = {b.r, b.g, b.b, b.a};
    for (int c = 0; c < 4 && same; ++c) same = std::abs(double(ca[c]) - double(cb[c])) <= 4 * unit;
    if (mode == Mode::z && same)
      same =
          std::bit_cast<std::uint32_t>(want.depth(i)) == std::bit_cast<std::uint32_t>(got.depth(i));
    if (!same && ++bad <= 5)
      ADD_FAILURE() << to_string(mode) << " " << to_string(fmt) << " rank " << rank << "/" << ranks
                    << " pixel " << i << ": cpu " << a.r << " " << a.g << " " << a.b << " " << a.a
                    << " gpu " << b.r << " " << b.g << " " << b.b << " " << b.a;
  }
  EXPECT_EQ(bad, 0);
  EXPECT_GT(covered, 0) << "the scene drew nothing for this rank";
}

TEST(CudaRender, DrawsTheCpuPartInEveryFormat) {
  if (!cuda_usable()) GTEST_SKIP() << "no usable GPU: " << cuda_unusable_reason();
  for (const Mode mode : {Mode::z, Mode::over})
    for (const ColorFormat fmt : {ColorFormat::rgba8, ColorFormat::rgba16f, ColorFormat::rgba32f}) {
      check_draw(mode, fmt, 0, 1, {}, 97, 61);
      check_draw(mode, fmt, 1, 3, {}, 131, 77);
      check_draw(mode, fmt, 2, 3, {2, 0, 1}, 64, 33);
    }
}

}  // namespace
}  // namespace numacomp::apps

int main(int argc, char** argv) {
  return numacomp::test::run_cuda_tests(argc, argv);
}
