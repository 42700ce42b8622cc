// The shipped camera graphs end to end: warehouse_camera_sim.yaml records 60 Hz images whose
// replay is bit-exact (and a changed world parameter is found), and camera_sequence.yaml plays
// its sequence to the end.
#include <filesystem>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {
using Catch::Contains;
using omniflow::testing::run_cli;
const std::filesystem::path kSource(OMNIFLOW_SOURCE_DIR);
}  // namespace

TEST_CASE("warehouse_camera_sim: 60 Hz images recorded, replayed bit for bit") {
  const auto log = omniflow::testing::make_temp_dir("camera-replay") / "camera.mcap";
  std::string out;
  REQUIRE(
      run_cli(fmt::format("run -q {} --duration 3 --set mission.report_png=\"''\" --record {}",
                          (kSource / "graphs/warehouse_camera_sim.yaml").string(), log.string()),
              out) == 0);
  REQUIRE(run_cli("log info " + log.string(), out) == 0);
  INFO(out);
  // 3 s at 60 Hz: frames at the first millisecond at or after k / 60 s, k = 0..179.
  CHECK_THAT(out, Contains("camera.image"));
  CHECK_THAT(out, Contains("180"));
  REQUIRE(run_cli("replay " + log.string() + " --verify", out) == 0);
  CHECK_THAT(out, Contains("0 differ"));
  // The camera is recomputed, not copied: a different noise level shows at the first frame.
  CHECK(run_cli("replay " + log.string() + " --verify --set camera.noise_stddev=3", out) == 6);
  CHECK_THAT(
      out,
      Contains("first divergence: node 'camera', port 'image', at 0.001 s"));  // visible 1 ms after
                                                                               // its pose
}

TEST_CASE("camera_sequence.yaml plays the TUM clip to its end") {
  std::string out;
  REQUIRE(run_cli("run " + (kSource / "graphs/camera_sequence.yaml").string(), out) == 0);
  CHECK_THAT(out, Contains("end of sequence after 200 frames"));
  CHECK_THAT(out, Contains("camera_sequence: 200 frames"));
}
