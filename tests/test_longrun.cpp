// Long runs leave nothing behind: over many frames, and over compositors rebuilt again and again
// with changing options (each one duplicates a communicator, creates shared-memory windows and
// progress flags), a rank's resident memory and open file descriptors stay flat after warm-up,
// and no shared-memory file is left in /dev/shm. Run under mpirun at several rank counts.
#include <gtest/gtest.h>
#include <mpi.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "runtime/resources.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::rank;
using test::ranks;
using test::world;

CompositeOptions options(int variant) {
  CompositeOptions o;
  o.mode = variant % 3 == 2 ? Mode::over : Mode::z;
  o.precision = variant % 2 ? ColorFormat::rgba8 : ColorFormat::rgba32f;
  o.encoding = variant % 4 < 2 ? Encoding::dense : Encoding::sparse;
  o.transport = variant % 5 == 0 ? "mpi" : "shm";
  o.strategy = Strategy::parse(variant % 2 ? "bswap" : "direct");
  return o;
}

void composite_frames(Compositor& c, const Image& in, Image& out, int frames) {
  for (int f = 0; f < frames; ++f)
    c.composite(in, rank() == c.options().root ? out.view() : ImageView());
}

// A few MiB of slack: the MPI library and the C library keep pools that settle after warm-up.
constexpr long kRssSlackKib = 4096;
// Resident memory and mappings are the C library's allocator's to keep flat; a sanitizer replaces
// that allocator with one that holds freed blocks back (AddressSanitizer's quarantine) and maps
// its own shadow, so under one only descriptors and /dev/shm are checked.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kOwnAllocator = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kOwnAllocator = false;
#else
constexpr bool kOwnAllocator = true;
#endif
#else
constexpr bool kOwnAllocator = true;
#endif

TEST(LongRun, ManyFramesKeepMemoryAndDescriptorsFlat) {
  const std::int64_t w = 96, h = 64;
  for (int variant = 0; variant < 4; ++variant) {
    SCOPED_TRACE("variant " + std::to_string(variant));
    const CompositeOptions o = options(variant);
    Compositor c(world(), w, h, o);
    const ImageDesc d{w, h, ColorFormat::rgba32f, o.mode != Mode::over};
    const std::vector<Image> inputs = test::make_images(d, ranks(), [](int r) {
      return test::ImageSpec{test::Content::translucent, 7, 0.5};
    });
    const Image& mine = inputs[static_cast<std::size_t>(rank())];
    Image out(ImageDesc{w, h, ColorFormat::rgba32f, o.mode != Mode::over});
    composite_frames(c, mine, out, 200);  // warm-up
    const ProcessUsage before = process_usage();
    composite_frames(c, mine, out, 1000);
    const ProcessUsage after = process_usage();
    if (kOwnAllocator) {
      EXPECT_LE(after.resident_kib - before.resident_kib, kRssSlackKib)
          << "resident KiB " << before.resident_kib << " -> " << after.resident_kib;
      EXPECT_EQ(after.mappings, before.mappings);
    }
    EXPECT_EQ(after.descriptors, before.descriptors);
  }
}

TEST(LongRun, RebuiltCompositorsLeaveNothingBehind) {
  const std::int64_t w = 48, h = 40;
  const ImageDesc d{w, h, ColorFormat::rgba32f, true};
  const std::vector<Image> inputs = test::make_images(d, ranks(), [](int r) {
    return test::ImageSpec{test::Content::opaque, 3, 0.5};
  });
  const Image& mine = inputs[static_cast<std::size_t>(rank())];
  Image out(d);
  auto build_and_run = [&](int variant) {
    Compositor c(world(), w, h, options(variant));
    composite_frames(c, mine, out, 20);
  };
  for (int v = 0; v < 10; ++v) build_and_run(v);  // warm-up: every variant once
  MPI_Barrier(world());
  const ProcessUsage before = process_usage();
  const long shm_before = directory_entries("/dev/shm");
  for (int v = 0; v < 30; ++v) build_and_run(v);
  MPI_Barrier(world());
  const ProcessUsage after = process_usage();
  const long shm_after = directory_entries("/dev/shm");
  if (kOwnAllocator) {
    EXPECT_LE(after.resident_kib - before.resident_kib, kRssSlackKib)
        << "resident KiB " << before.resident_kib << " -> " << after.resident_kib;
    EXPECT_LE(after.mappings, before.mappings + 2)
        << "mappings " << before.mappings << " -> " << after.mappings;
  }
  EXPECT_EQ(after.descriptors, before.descriptors);
  // Other jobs may create or remove files meanwhile; this job's windows must not pile up.
  if (shm_before >= 0) {
    EXPECT_LE(shm_after, shm_before + 2) << "files in /dev/shm";
  }
}

}  // namespace
}  // namespace numacomp
