// The mapper in the paper's closed loop (graphs/warehouse_vision.yaml), over its first seconds:
// a grid before VO's first keyframe, free space where the robot drove, keyframes refreshed and
// replaced rather than added twice, and bit-identical grids whatever the thread count.
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <set>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {

#ifdef OMNIFLOW_SANITIZE_BUILD
constexpr const char* kDuration = "scheduler.duration_s=6";  // ten times slower under ASan
constexpr std::size_t kMinTruePoses = 5000;
// Free cells seen by the end: 851 at 6 s and 1349 at 10 s with the graph of 2026-12-22 (its
// paths keep to the middle, so the camera sweeps less of the dock's sides early on); 691 and
// 763 with that of 2026-12-23, whose planner re-plans twice at the dock in those seconds.
constexpr std::ptrdiff_t kMinFreeCells = 500;
#else
constexpr const char* kDuration = "scheduler.duration_s=10";
constexpr std::size_t kMinTruePoses = 9000;
constexpr std::ptrdiff_t kMinFreeCells = 600;
#endif

std::uint8_t cell_at(const omniflow::OccupancyGrid& grid, double x_m, double z_m) {
  const auto c = static_cast<std::int64_t>(std::floor((x_m - grid.origin_x_m) / grid.resolution_m));
  const auto r = static_cast<std::int64_t>(std::floor((z_m - grid.origin_z_m) / grid.resolution_m));
  REQUIRE(c >= 0);
  REQUIRE(r >= 0);
  REQUIRE(c < grid.width_cells);
  REQUIRE(r < grid.height_cells);
  return grid.cells[static_cast<std::size_t>(r * grid.width_cells + c)];
}

}  // namespace

TEST_CASE("the vision tour's first seconds: a map built as the robot goes") {
  const std::filesystem::path graph =
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_vision.yaml";
  std::uint64_t first_digest = 0;
  for (int threads : {1, 3}) {
    INFO(threads << " threads");
    auto outcome = omniflow::testing::run_graph_file(
        graph,
        {kDuration, "scheduler.threads=" + std::to_string(threads), "mission.report_png=''"});
    REQUIRE(outcome.error.empty());
    const auto& grids = outcome.grids["mapper.grid"];
    REQUIRE(grids.size() > 10);
    // The first grid, before any keyframe: the building's footprint, all unknown, so that the
    // planner can plan and the robot move (VO initialises on the wheels' baseline).
    const auto& first = grids.front();
    CHECK(first.header.stamp_ns == 0);
    CHECK(first.width_cells == 300);
    CHECK(first.height_cells == 200);
    CHECK(std::count(first.cells.begin(), first.cells.end(), omniflow::OccupancyGrid::kUnknown) ==
          300 * 200);
    // The planner answered "no map" first and the mission asked again: the robot drives.
    const auto& paths = outcome.paths["planner.path"];
    REQUIRE(!paths.empty());
    CHECK(paths.front().status == omniflow::PathStatus::kNoMap);
    CHECK(std::any_of(paths.begin(), paths.end(),
                      [](const auto& p) { return p.status == omniflow::PathStatus::kValid; }));
    // Where the robot drove is free (or not yet decided), never blocked; free space was seen.
    const auto& last = grids.back();
    const auto& truth = outcome.poses["robot.true_pose"];
    REQUIRE(truth.size() > kMinTruePoses);
    std::size_t free_on_path = 0, samples = 0;
    for (std::size_t k = 0; k < truth.size(); k += 100) {
      const std::uint8_t c = cell_at(last, truth[k].x_m, truth[k].z_m);
      CHECK(c != omniflow::OccupancyGrid::kBlocked);
      free_on_path += c == omniflow::OccupancyGrid::kFree ? 1 : 0;
      ++samples;
    }
    CHECK(free_on_path > samples / 2);
    CHECK(std::count(last.cells.begin(), last.cells.end(), omniflow::OccupancyGrid::kFree) >
          kMinFreeCells);
    // VO refreshes the current keyframe's set (one sequence number, one stamp: its image's) and
    // then replaces it with the final version.
    const auto& sets = outcome.point_sets["vo.keyframe_points"];
    std::map<std::uint32_t, std::set<std::int64_t>> stamps;
    std::map<std::uint32_t, int> count;
    for (const auto& s : sets) {
      stamps[s.header.sequence_number].insert(s.header.stamp_ns);
      ++count[s.header.sequence_number];
    }
    REQUIRE(count.size() >= 2);
    bool refreshed = false;
    for (const auto& [keyframe, n] : count) {
      INFO("keyframe " << keyframe);
      CHECK(stamps[keyframe].size() == 1);
      refreshed |= n > 1;
    }
    CHECK(refreshed);
    if (threads == 1) {
      first_digest = outcome.digests["mapper.grid"];
    } else {
      CHECK(outcome.digests["mapper.grid"] == first_digest);
    }
  }
}

TEST_CASE(
    "a recorded vision run replays bit for bit, and a changed VO or mapper parameter is located") {
  const std::filesystem::path graph =
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_vision.yaml";
  const auto dir = omniflow::testing::make_temp_dir("vision-replay");
  const auto log = dir / "vision.mcap";
  std::string output;
  // 4 s: VO initialised, keyframes mapped, the robot under way (the run is cut short, which is
  // not a failure of the mission).
  REQUIRE(omniflow::testing::run_cli("run -q " + graph.string() +
                                         " --duration 4 --set \"mission.report_png=''\" --record " +
                                         log.string(),
                                     output) == 0);
  INFO(output);
  CHECK(omniflow::testing::run_cli("replay " + log.string() + " --verify", output) == 0);
  CHECK(output.find(" 0 differ") != std::string::npos);
  CHECK(omniflow::testing::run_cli(
            "replay " + log.string() + " --verify --set mapper.carve_margin_m=0", output) == 6);
  CHECK(output.find("first divergence: node 'mapper', port 'grid'") != std::string::npos);
  // A changed VO parameter diverges at VO itself, upstream of the mapper.
  CHECK(omniflow::testing::run_cli(
            "replay " + log.string() + " --verify --set vo.gradient_threshold=9", output) == 6);
  CHECK(output.find("first divergence: node 'vo'") != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("the vision tour reaches its first aisle with no collision, on several seeds") {
#ifdef OMNIFLOW_SANITIZE_BUILD
  SUCCEED("a minute of the closed loop per seed is ten times slower under ASan: release only");
#else
  // The first goal is 8 m from the dock, round a pallet and along a rack it sees only at a
  // grazing angle: before the mapper kept such faces, every seed drove into it. Not every seed
  // reaches it yet (the goal): which ones do changes with any change to the noise's
  // realisation, at a rate of about 7 in 8 since the clearance band and the building's lines
  // (grid_mapper README, "The first aisle's test"). So this is a rate over eight seeds, with a
  // floor that a change of realisation alone passes 99 % of the time at that rate (95 % at 5 in
  // 8, the rate before them), and it says which seeds reached it.
  const std::filesystem::path graph =
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_vision.yaml";
  const auto dir = omniflow::testing::make_temp_dir("vision-first-aisle");
  const auto goals = dir / "first_aisle.yaml";
  {
    std::ofstream file(goals);
    file << "goals:\n  - {name: aisle 1, x_m: 10.0, z_m: 5.25}\n";
  }
  struct Run {
    int code = -1;
    std::string output;
  };
  auto run = [&](int seed) {
    Run r;
    // A goal not reached in 120 s is given up: the seeds that reach it do in under 90 s.
    r.code = omniflow::testing::run_cli(
        "run -q " + graph.string() +
            " --set \"mission.report_png=''\" --set mission.goals=" + goals.string() +
            " --set mission.goal_timeout_s=120 --set scheduler.seed=" + std::to_string(seed),
        r.output);
    return r;
  };
  std::map<int, Run> runs;
  for (int seed = 1; seed <= 8; seed += 2) {  // two at a time, one per core
    auto second = std::async(std::launch::async, run, seed + 1);
    runs[seed] = run(seed);
    runs[seed + 1] = second.get();
  }
  int reached = 0;
  std::string which;
  for (const auto& [seed, r] : runs) {
    const bool clean = r.output.find("mission: 1 of 1 goals reached") != std::string::npos &&
                       r.output.find("collisions: 0") != std::string::npos;
    // The mission fails the run on a goal given up or any collision, and only then.
    CHECK((r.code == 0) == clean);
    if (clean) {
      ++reached;
      which += fmt::format(" {}", seed);
    }
  }
  INFO("reached cleanly on " << reached << " of 8 seeds:" << which);
  WARN("the first aisle reached with no collision on " << reached << " of 8 seeds:" << which);
  CHECK(reached >= 5);
  std::filesystem::remove_all(dir);
#endif
}
