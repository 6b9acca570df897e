// Long runs leave nothing behind: over many frames, and over compositors rebuilt again and again
// with changing options (each one duplicates a communicator, creates shared-memory windows and
// progress flags), a rank's resident memory and open file descriptors stay flat after warm-up,
// and no shared-memory file is left in /dev/shm. Run under mpirun at several rank counts.
#include <dirent.h>
#include <gtest/gtest.h>
#include <mpi.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "collectives/compositor.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::rank;
using test::ranks;
using test::world;

// Resident set size of this process, KiB (VmRSS in /proc/self/status).
long resident_kib() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return -1;
  char line[256];
  long kib = -1;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "VmRSS:", 6) == 0) kib = std::strtol(line + 6, nullptr, 10);
  std::fclose(f);
  return kib;
}

// Entries of a directory (open descriptors in /proc/self/fd, files in /dev/shm).
long entries(const char* dir) {
  DIR* d = opendir(dir);
  if (!d) return -1;
  long n = 0;
  while (const dirent* e = readdir(d))
    if (e->d_name[0] != '.') ++n;
  closedir(d);
  return n;
}

// Lines of /proc/self/maps: a leaked shared-memory window or segment is a mapping more.
long mappings() {
  std::FILE* f = std::fopen("/proc/self/maps", "r");
  if (!f) return -1;
  long n = 0;
  for (int c; (c = std::fgetc(f)) != EOF;) n += c == '\n';
  std::fclose(f);
  return n;
}

struct Usage {
  long rss = 0, fds = 0, maps = 0;
};
Usage usage() {
  return {resident_kib(), entries("/proc/self/fd"), mappings()};
}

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
    const Usage before = usage();
    composite_frames(c, mine, out, 1000);
    const Usage after = usage();
    EXPECT_LE(after.rss - before.rss, kRssSlackKib)
        << "resident KiB " << before.rss << " -> " << after.rss;
    EXPECT_EQ(after.fds, before.fds);
    EXPECT_EQ(after.maps, before.maps);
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
  const Usage before = usage();
  const long shm_before = entries("/dev/shm");
  for (int v = 0; v < 30; ++v) build_and_run(v);
  MPI_Barrier(world());
  const Usage after = usage();
  const long shm_after = entries("/dev/shm");
  EXPECT_LE(after.rss - before.rss, kRssSlackKib)
      << "resident KiB " << before.rss << " -> " << after.rss;
  EXPECT_EQ(after.fds, before.fds);
  EXPECT_LE(after.maps, before.maps + 2) << "mappings " << before.maps << " -> " << after.maps;
  // Other jobs may create or remove files meanwhile; this job's windows must not pile up.
  if (shm_before >= 0) {
    EXPECT_LE(shm_after, shm_before + 2) << "files in /dev/shm";
  }
}

}  // namespace
}  // namespace numacomp
