// The EXR reader against hostile headers (docs/RELIABILITY.md): windows whose area wraps 64 bits,
// windows and attributes larger than the file can justify. Each must end in numacomp::Error
// before anything of the size the header asks for is allocated. The inputs the EXR fuzzer found
// are read back from its corpus too.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <climits>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/image_io.hpp"

namespace numacomp {
namespace {

namespace fs = std::filesystem;

std::vector<char> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void spit(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<long>(bytes.size()));
}

// Overwrites the box2i value of attribute `name` (xmin, ymin, xmax, ymax, little-endian).
void set_box(std::vector<char>& f, const std::string& name, std::int32_t x0, std::int32_t y0,
             std::int32_t x1, std::int32_t y1) {
  const std::string key = name + std::string(1, '\0') + "box2i" + std::string(1, '\0');
  const auto at = std::search(f.begin(), f.end(), key.begin(), key.end());
  ASSERT_NE(at, f.end()) << name;
  const std::int32_t v[4] = {x0, y0, x1, y1};
  std::memcpy(&*(at + static_cast<long>(key.size()) + 4), v, sizeof v);
}

class ExrReader : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!have_exr()) GTEST_SKIP() << "built without OpenEXR";
    dir_ = fs::temp_directory_path() / ("numacomp-test-exr-" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    Image img(ImageDesc{4, 4, ColorFormat::rgba32f, true});
    for (std::int64_t i = 0; i < 16; ++i) {
      img.set(i, {0.5f, 0.25f, 0.125f, 1.0f});
      img.set_depth(i, 0.5f);
    }
    good_ = (dir_ / "good.exr").string();
    write_exr(good_, img.view(), true);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string patched(const std::vector<char>& bytes) {
    const std::string p = (dir_ / "patched.exr").string();
    spit(p, bytes);
    return p;
  }
  fs::path dir_;
  std::string good_;
};

TEST_F(ExrReader, ReadsAGoodFile) {
  const ExrFile e = read_exr(good_);
  EXPECT_EQ(e.image.desc().width, 4);
  EXPECT_TRUE(e.has_depth);
  EXPECT_EQ(e.image.get(5).r, 0.5f);
}

// A display window of 2^32 x 2^32 pixels: the area, 2^64, wrapped to 0 and passed the area check,
// and the image allocated for it was far smaller than the pixels written into it.
TEST_F(ExrReader, RefusesWindowsWhoseAreaWraps) {
  std::vector<char> f = slurp(good_);
  set_box(f, "displayWindow", INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
  EXPECT_THROW(read_exr(patched(f)), Error);
  f = slurp(good_);
  set_box(f, "dataWindow", INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
  EXPECT_THROW(read_exr(patched(f)), Error);
}

// A data window of 30000 x 30000 pixels (under the absolute bound of 2^30) in a file of a few
// hundred bytes: reading it allocated 18 GB of planes.
TEST_F(ExrReader, RefusesWindowsTheFileCannotHold) {
  std::vector<char> f = slurp(good_);
  set_box(f, "dataWindow", 0, 0, 29999, 29999);
  try {
    read_exr(patched(f));
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("larger than"), std::string::npos) << e.what();
  }
  f = slurp(good_);
  set_box(f, "displayWindow", 0, 0, 29999, 29999);
  EXPECT_THROW(read_exr(patched(f)), Error);
  // A partial image: a small data window in a display window of 8K UHD is fine.
  f = slurp(good_);
  set_box(f, "displayWindow", 0, 0, 7679, 4319);
  const ExrFile e = read_exr(patched(f));
  EXPECT_EQ(e.image.desc().width, 7680);
  EXPECT_EQ(e.data_width, 4);
}

// An attribute that declares more bytes than the file has: OpenEXR allocated the declared size.
TEST_F(ExrReader, RefusesAttributesLargerThanTheFile) {
  std::vector<char> f = slurp(good_);
  const std::string key = std::string("compression") + '\0' + "compression" + '\0';
  const auto at = std::search(f.begin(), f.end(), key.begin(), key.end());
  ASSERT_NE(at, f.end());
  const std::int32_t size = 1 << 30;
  std::memcpy(&*(at + static_cast<long>(key.size())), &size, 4);
  EXPECT_THROW(read_exr(patched(f)), Error);
}

// What the fuzzer found (tests/fuzz/corpus/fuzz_exr/regress-*): each is refused cleanly.
TEST_F(ExrReader, FuzzerFindings) {
  int seen = 0;
  for (const auto& entry : fs::directory_iterator(NUMACOMP_FUZZ_CORPUS "/fuzz_exr")) {
    if (entry.path().filename().string().rfind("regress-", 0) != 0) continue;
    ++seen;
    SCOPED_TRACE(entry.path().string());
    EXPECT_THROW(read_exr(entry.path().string()), Error);
  }
  EXPECT_GT(seen, 0);
}

}  // namespace
}  // namespace numacomp
