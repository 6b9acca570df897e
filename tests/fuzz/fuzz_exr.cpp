// The EXR reader (runtime/image_io.hpp read_exr) on any bytes, written to a temporary file since
// it reads a path: it must return an image or throw numacomp::Error, and may not allocate more
// than the file's size justifies (scripts/fuzz runs it with a malloc limit that a header
// asking for absurd windows would exceed).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "runtime/error.hpp"
#include "runtime/image_io.hpp"

namespace {
std::string path;
}

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  path = (std::filesystem::temp_directory_path() /
          ("numacomp-fuzz-exr-" + std::to_string(getpid()) + ".exr"))
             .string();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  try {
    const numacomp::ExrFile e = numacomp::read_exr(path);
    // What it returns must describe itself consistently.
    if (e.image.desc().width <= 0 || e.image.desc().height <= 0 || e.data_width <= 0 ||
        e.data_height <= 0 || e.image.desc().depth != e.has_depth)
      std::abort();
  } catch (const numacomp::Error&) {
  }
  return 0;
}
