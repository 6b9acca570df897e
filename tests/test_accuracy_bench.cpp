// `numacomp bench --accuracy` end to end under mpirun (P = 1, 3, 4): run_accuracy_bench on small
// images of every scene with the default variants, then the root reads the JSON it wrote and checks
// that every variant was timed, counted and checked, that the errors are within the bounds of
// tests/test_util.hpp, that precision orders the errors as it must, and that the plot is a PNG.
#include <gtest/gtest.h>
#include <mpi.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "apps/accuracy.hpp"
#include "runtime/error.hpp"
#include "test_util.hpp"

namespace numacomp {
namespace {

using test::rank;
using test::ranks;
using test::world;

TEST(AccuracyBench, WritesTableJsonAndPlot) {
  const std::string dir = "accuracy_bench_np" + std::to_string(ranks());
  if (rank() == 0) std::filesystem::create_directories(dir);
  MPI_Barrier(world());
  apps::AccuracyOptions o;
  o.width = 40;
  o.height = 24;
  o.frames = 2;
  o.warmup = 1;
  o.json = dir + "/accuracy.json";
  o.plot = dir + "/accuracy.png";
  o.transport = "mpi";
  EXPECT_EQ(apps::run_accuracy_bench(world(), o), 0);
  if (rank() != 0) return;

  std::ifstream in(o.json);
  ASSERT_TRUE(in.good()) << o.json;
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["ranks"], ranks());
  EXPECT_EQ(j["width"], 40);
  const nlohmann::json& runs = j["runs"];
  const int P = ranks();
  // Default variants: six in over mode (random, volume), nine in z mode (mesh).
  ASSERT_EQ(runs.size(), 6u + 6u + 9u);
  std::map<std::string, const nlohmann::json*> by;
  for (const nlohmann::json& r : runs) {
    const std::string key = r["scene"].get<std::string>() + " " + r["variant"].get<std::string>();
    by[key] = &r;
    EXPECT_EQ(r["frames"], 2) << key;
    EXPECT_GT(r["total_ms"].get<double>(), 0) << key;
    if (P > 1) {
      EXPECT_GT(r["bytes_sent"].get<double>(), 0) << key;
    }
    ASSERT_TRUE(r.contains("error") && r.contains("compositing_error")) << key;
    // The blends themselves stay within the over-mode bound: the working format rounds each
    // blend, and a narrower wire rounds each node of the blend tree at most once, when it moves.
    // A narrower wire rounds every transferred node to it as well: both bounds add up (a
    // little slack covers the float blends between the wire roundings).
    const ColorFormat narrow = parse_color_format(r["wire_color"].get<std::string>());
    const ColorFormat work = parse_color_format(r["precision"].get<std::string>());
    const double tol =
        narrow == work ? test::over_tolerance(P, work)
                       : test::over_tolerance(P, narrow) + test::over_tolerance(P, work) + P * 1e-6;
    const double comp = r["compositing_error"]["max_abs"].get<double>();
    if (r["mode"] == "over") {
      EXPECT_LE(comp, tol + 1e-12) << key;
    }
    // z mode with float depth selects the same fragments as the reference (quantised depth may
    // merge depths closer than its step, which the bench reports as changed winners).
    if (r["mode"] == "z" && r["wire_depth"] == "f32") {
      EXPECT_EQ(comp, 0.0) << key;
      EXPECT_EQ(r["pixels_differ"].get<std::int64_t>(), 0) << key << ": a winner changed";
    }
  }
  // More bits, less error: rounding the inputs dominates, so rgba8 > rgba16f > rgba32f in RMSE
  // against the float64 reference of the float inputs, in every scene that has translucency.
  for (const char* sc : {"random", "volume"}) {
    auto rmse = [&](const char* v) {
      return (*by.at(std::string(sc) + " " + v))["error"]["rmse"].get<double>();
    };
    EXPECT_GT(rmse("rgba8"), rmse("rgba16f")) << sc;
    EXPECT_GT(rmse("rgba16f"), rmse("rgba32f")) << sc;
    EXPECT_LT(rmse("rgba32f"), 1e-6) << sc;
    EXPECT_GT(rmse("rgba32f/wire=rgba8"), rmse("rgba32f/wire=rgba16f")) << sc;
  }
  // z mode with float depth selects fragments: exact but for rounding the inputs.
  EXPECT_EQ((*by.at("mesh rgba32f"))["error"]["max_abs"].get<double>(), 0.0);

  std::ifstream png(o.plot, std::ios::binary);
  char sig[8] = {};
  png.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG") << o.plot;
}

TEST(AccuracyBench, BadOptionsFailOnEveryRankAlike) {
  apps::AccuracyOptions o;
  o.width = 8;
  o.height = 8;
  o.scenes = {"random,teapot"};
  std::string msg;
  try {
    apps::run_accuracy_bench(world(), o);
  } catch (const CollectiveError& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("unknown accuracy scene 'teapot'"), std::string::npos) << msg;
  const auto all = test::allgather_strings(world(), msg);
  for (const std::string& m : all) EXPECT_EQ(m, all[0]);
  o.scenes = {"random"};
  o.variants = {"rgba8/wire=rgba16f"};
  msg.clear();
  try {
    apps::run_accuracy_bench(world(), o);
  } catch (const CollectiveError& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("wider than the working precision"), std::string::npos) << msg;
}

}  // namespace
}  // namespace numacomp
