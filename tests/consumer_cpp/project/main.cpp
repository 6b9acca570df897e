// docs/API.md's C++ API example as a whole program: every rank draws a small partial image (one
// horizontal band nearer than the rest), numacomp composites them in z mode at half precision, and
// the root checks the result against the serial reference; built with CUDA, the same frame again
// through the GPU example (from GPU memory where every rank has a GPU). Built outside numacomp's
// build, against an installed numacomp, at the compiler's default C++ standard by
// tests/consumer_cpp/*.cmake.
#include <mpi.h>
#include <numacomp.hpp>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <vector>

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const std::int64_t width = 24, height = 16;
  int bad = 0;
  try {
    // Every rank: its partial image, premultiplied RGBA float and depth, in its own buffers.
    // Rank r's colour is (r + 1) / 32 in red; it is nearest on rows r % height.
    auto fill = [&](int r, std::vector<float>& rgba, std::vector<float>& depth) {
      rgba.assign(static_cast<std::size_t>(width * height * 4), 0.0f);
      depth.assign(static_cast<std::size_t>(width * height), 1.0f);
      for (std::int64_t i = 0; i < width * height; ++i) {
        const std::int64_t x = i % width, y = i / width;
        float* p = &rgba[static_cast<std::size_t>(4 * i)];
        p[0] = static_cast<float>(r + 1) / 32.0f;
        p[1] = static_cast<float>(x) / static_cast<float>(width);
        p[2] = static_cast<float>(y) / static_cast<float>(height);
        p[3] = 1.0f;
        depth[static_cast<std::size_t>(i)] =
            y == r % height ? 0.25f : 0.5f + 0.01f * static_cast<float>((r * 7 + x) % 13);
      }
    };
    std::vector<float> my_rgba, my_depth;
    fill(rank, my_rgba, my_depth);

    numacomp::CompositeOptions opts;
    opts.mode = numacomp::Mode::z;
    // The README's "radixk:4,2" needs exactly 8 ranks; other counts let numacomp choose.
    opts.strategy = numacomp::Strategy::parse(size == 8 ? "radixk:4,2" : "auto");
    opts.precision = numacomp::ColorFormat::rgba16f;  // composite and send half floats
    numacomp::Compositor comp(MPI_COMM_WORLD, width, height, opts);  // collective

    const numacomp::ImageDesc desc{width, height, numacomp::ColorFormat::rgba32f, /*depth=*/true};
    const numacomp::ConstImageView mine(desc, my_rgba.data(), my_depth.data());
    numacomp::Image result;  // only the root needs one
    if (rank == opts.root) result = numacomp::Image(desc);
    const numacomp::FrameStats st =
        comp.composite(mine, rank == opts.root ? result.view() : numacomp::ImageView{});
    const numacomp::FrameStats all = numacomp::reduce_stats(MPI_COMM_WORLD, st);

    if (rank == opts.root) {
      // The serial float64 reference of every rank's input at the same precision: z mode is exact.
      std::vector<std::vector<float>> rgba(static_cast<std::size_t>(size)),
          depth(static_cast<std::size_t>(size));
      std::vector<numacomp::ConstImageView> inputs;
      for (int r = 0; r < size; ++r) {
        fill(r, rgba[static_cast<std::size_t>(r)], depth[static_cast<std::size_t>(r)]);
        inputs.emplace_back(desc, rgba[static_cast<std::size_t>(r)].data(),
                            depth[static_cast<std::size_t>(r)].data());
      }
      const numacomp::ReferenceImage ref =
          numacomp::reference_composite(inputs, opts.mode, opts.order, opts.precision);
      const numacomp::ErrorStats e = numacomp::compare(result, ref);
      bad = e.max_abs != 0 || e.depth_mismatches != 0;
      std::printf(
          "hello_numacomp: %d ranks, %d rounds, %llu bytes sent, max error %g, %lld depth"
          " mismatches\n",
          size, comp.plan().rounds(), static_cast<unsigned long long>(all.bytes_sent), e.max_abs,
          static_cast<long long>(e.depth_mismatches));
    }
#ifdef NUMACOMP_HAVE_CUDA
    // docs/API.md's GPU example: the same frame from GPU memory where every rank has a usable GPU
    // (otherwise device automatic composites on the CPU, from host memory, and says why). The
    // result equals the CPU's bit for bit.
    numacomp::select_device(MPI_COMM_WORLD);  // collective
    opts.device = numacomp::Device::automatic;
    numacomp::Compositor gpu(MPI_COMM_WORLD, width, height, opts);  // collective
    const bool on_gpu = gpu.device() == numacomp::Device::gpu;
    numacomp::DeviceImage d_mine;
    if (on_gpu) {
      d_mine = numacomp::DeviceImage(desc);
      d_mine.upload(mine);
    }
    numacomp::Image again;
    if (rank == opts.root) again = numacomp::Image(desc);
    gpu.composite(on_gpu ? d_mine.view() : mine,
                  rank == opts.root ? again.view() : numacomp::ImageView{});
    if (rank == opts.root) {
      const numacomp::ConstImageView a = result.view(), b = again.view();
      const bool same =
          std::memcmp(a.color(), b.color(), desc.color_bytes()) == 0 &&
          std::memcmp(a.depth(), b.depth(), static_cast<std::size_t>(desc.pixels()) * 4) == 0;
      bad = bad || !same;
      std::printf("hello_numacomp: device %s%s%s: %s\n", on_gpu ? "gpu" : "cpu",
                  gpu.device_note().empty() ? "" : ", ", gpu.device_note().c_str(),
                  same ? "the same bytes" : "DIFFERENT bytes");
    }
#endif
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hello_numacomp: rank %d: %s\n", rank, e.what());
    bad = 1;
  }
  MPI_Allreduce(MPI_IN_PLACE, &bad, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return bad;
}
