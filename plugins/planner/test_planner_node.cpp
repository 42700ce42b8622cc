// The planner node in a graph: metric waypoints on cell centres, inflation, and status codes.
#include <algorithm>
#include <cmath>
#include <string>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {
// 10 x 5 cells of 0.1 m; a wall in column 5 with a gap in the last row.
std::string graph(const std::string& start, const std::string& goal,
                  const std::string& extra = "") {
  return R"(
scheduler: {base_rate_hz: 100, duration_s: 0.05}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 100, deadline_s: 0,
     params: {rows: "placeholder", resolution_m: 0.1}}
  - {name: start, plugin: pose_source, rate_hz: 100, deadline_s: 0, params: {)" +
         start + R"(}}
  - {name: goal, plugin: pose_source, rate_hz: 100, deadline_s: 0, params: {)" +
         goal + R"(}}
  - {name: planner, plugin: planner, rate_hz: 100, deadline_s: 0, params: {)" +
         extra + R"(}}
connections:
  - map.grid -> planner.grid
  - start.pose -> planner.pose
  - goal.pose -> planner.goal
)";
}
const char* kRows = ".....#..../.....#..../.....#..../.....#..../..........";
std::string with_rows(std::string yaml) {
  const auto at = yaml.find("rows: \"");
  yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, kRows);
  return yaml;
}
}  // namespace

TEST_CASE("the planner goes around the wall, through the gap, on cell centres") {
  for (const char* algorithm : {"astar", "jps", "dijkstra"}) {
    INFO(algorithm);
    const auto outcome = omniflow::testing::run_graph(with_rows(graph(
        "x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", std::string("algorithm: ") + algorithm)));
    REQUIRE(outcome.error.empty());
    const auto& paths = outcome.paths.at("planner.path");
    REQUIRE(paths.size() == 5);
    const omniflow::Path& path = paths.back();
    REQUIRE(path.status == omniflow::PathStatus::kValid);
    REQUIRE(path.waypoints.size() >= 10);
    CHECK(path.waypoints.front().x_m == Approx(0.05));
    CHECK(path.waypoints.back().x_m == Approx(0.95));
    bool through_gap = false;
    for (const auto& w : path.waypoints) {
      const int column = static_cast<int>(std::floor(w.x_m / 0.1));
      const int row = static_cast<int>(std::floor(w.z_m / 0.1));
      CHECK(!(column == 5 && row < 4));  // never through the wall
      through_gap |= column == 5 && row == 4;
      CHECK(std::abs(w.x_m / 0.1 - std::floor(w.x_m / 0.1) - 0.5) < 1e-9);  // cell centre
    }
    CHECK(through_gap);
    // Each waypoint faces along its next step, and the last along its last step.
    for (std::size_t k = 0; k + 1 < path.waypoints.size(); ++k) {
      const auto& a = path.waypoints[k];
      const auto& b = path.waypoints[k + 1];
      CHECK(a.theta_rad == Approx(std::atan2(b.z_m - a.z_m, b.x_m - a.x_m)));
    }
    const auto& last = path.waypoints.back();
    const auto& before = path.waypoints[path.waypoints.size() - 2];
    CHECK(last.theta_rad == Approx(std::atan2(last.z_m - before.z_m, last.x_m - before.x_m)));
    // Without corner cutting the wall is passed in the gap row itself: 4 diagonals down to it,
    // 2 straight steps through it, 3 diagonals up and 1 straight step to the goal.
    CHECK(path.length_m == Approx(0.1 * (7 * std::sqrt(2.0) + 3.0)).epsilon(1e-9));
  }
}

TEST_CASE("no path, blocked ends and out-of-map are statuses, not empty successes") {
  const std::string walled = ".....#..../.....#..../.....#..../.....#..../.....#....";
  auto status = [&](const std::string& start, const std::string& goal, const std::string& extra,
                    bool closed) {
    std::string yaml = with_rows(graph(start, goal, extra));
    if (closed) {
      const auto at = yaml.find(kRows);
      yaml.replace(at, std::string(kRows).size(), walled);
    }
    const auto outcome = omniflow::testing::run_graph(yaml);
    REQUIRE(outcome.error.empty());
    const auto& path = outcome.paths.at("planner.path").back();
    if (path.status != omniflow::PathStatus::kValid) CHECK(path.waypoints.empty());
    return path.status;
  };
  CHECK(status("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", "", true) ==
        omniflow::PathStatus::kNoPath);
  CHECK(status("x_m: 0.55, z_m: 0.05", "x_m: 0.95, z_m: 0.05", "", false) ==
        omniflow::PathStatus::kStartBlocked);
  CHECK(status("x_m: 0.05, z_m: 0.05", "x_m: 0.55, z_m: 0.15", "", false) ==
        omniflow::PathStatus::kGoalBlocked);
  CHECK(status("x_m: 0.05, z_m: 0.05", "x_m: 3.0, z_m: 0.05", "", false) ==
        omniflow::PathStatus::kOutOfMap);
  // Inflated by one cell, the one-cell gap closes (the start stays free).
  CHECK(status("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", "inflation_radius_m: 0.1", false) ==
        omniflow::PathStatus::kNoPath);
  // A start inside the inflation (but not in the wall) leaves it first: here to the west,
  // where the closed gap leaves no way east.
  CHECK(status("x_m: 0.45, z_m: 0.05", "x_m: 0.95, z_m: 0.05", "inflation_radius_m: 0.1", false) ==
        omniflow::PathStatus::kNoPath);
}

TEST_CASE("a robot inside the inflation plans its way out of it first") {
  const auto outcome = omniflow::testing::run_graph(
      with_rows(graph("x_m: 0.45, z_m: 0.05", "x_m: 0.05, z_m: 0.05", "inflation_radius_m: 0.1")));
  REQUIRE(outcome.error.empty());
  const omniflow::Path& path = outcome.paths.at("planner.path").back();
  REQUIRE(path.status == omniflow::PathStatus::kValid);
  REQUIRE(path.waypoints.size() >= 3);
  CHECK(path.waypoints.front().x_m == Approx(0.45));  // the robot's own cell, in the inflation
  CHECK(path.waypoints[1].x_m == Approx(0.35));       // then out, westwards
  CHECK(path.waypoints.back().x_m == Approx(0.05));
  CHECK(path.length_m == Approx(0.4).epsilon(1e-9));  // four straight steps
}

TEST_CASE("jps on a 4-connected grid is refused at configure") {
  const auto outcome = omniflow::testing::run_graph(
      with_rows(graph("x_m: 0.05", "x_m: 0.95", "algorithm: jps, connectivity: 4")));
  CHECK_THAT(outcome.error, Catch::Contains("jps is defined here for 8-connected grids"));
}

TEST_CASE("unknown cells just behind a mapped obstacle count as blocked when asked") {
  // Row 0 is the aisle, seen free; a rack's face is mapped in row 1 (columns 0-5), the rack's
  // inside unknown behind it. The goal is beyond the rack: unknown-as-free turns round the
  // face's end and straight back behind it; with 0.25 m of unknown behind an obstacle blocked,
  // the path keeps 2.5 cells from the face.
  const std::string rows = "........../######..../uuuuuuuuuu/uuuuuuuuuu/uuuuuuuuuu";
  auto plan = [&](const std::string& extra) {
    std::string yaml =
        graph("x_m: 0.05, z_m: 0.05", "x_m: 0.25, z_m: 0.45", "unknown_is_blocked: false" + extra);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
    const auto outcome = omniflow::testing::run_graph(yaml);
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  const auto crosses_behind_face = [](const omniflow::Path& path) {
    for (const auto& w : path.waypoints) {
      const int column = static_cast<int>(std::floor(w.x_m / 0.1));
      const int row = static_cast<int>(std::floor(w.z_m / 0.1));
      if (row >= 2 && row <= 3 && column <= 5) return true;
    }
    return false;
  };
  const omniflow::Path free_unknown = plan("");
  REQUIRE(free_unknown.status == omniflow::PathStatus::kValid);
  CHECK(crosses_behind_face(free_unknown));
  const omniflow::Path shadowed = plan(", unknown_near_blocked_m: 0.25");
  REQUIRE(shadowed.status == omniflow::PathStatus::kValid);
  CHECK_FALSE(crosses_behind_face(shadowed));
  CHECK(shadowed.length_m > free_unknown.length_m);
}

TEST_CASE("one false obstacle in an unexplored aisle closes it only when any one cell may") {
  // An aisle seen only from its entrance (columns 0-3, free): rack faces mapped in rows 1 and 9,
  // the aisle between them unknown, and one false obstacle in its middle (column 10, row 5), as
  // a depth that converged wrong puts there. With 0.2 m of unknown behind an obstacle blocked,
  // the faces leave rows 4-6 of the aisle, and the speck's own disc closes those.
  const std::string rows =
      "....uuuuuuuuuuuuuuuu/....################/....uuuuuuuuuuuuuuuu/"
      "....uuuuuuuuuuuuuuuu/....uuuuuuuuuuuuuuuu/....uuuuuu#uuuuuuuuu/"
      "....uuuuuuuuuuuuuuuu/....uuuuuuuuuuuuuuuu/....uuuuuuuuuuuuuuuu/"
      "....################/....uuuuuuuuuuuuuuuu";
  auto plan = [&](const std::string& extra) {
    std::string yaml = graph("x_m: 0.15, z_m: 0.55", "x_m: 1.85, z_m: 0.55",
                             "unknown_is_blocked: false, unknown_near_blocked_m: 0.2" + extra);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
    const auto outcome = omniflow::testing::run_graph(yaml);
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  CHECK(plan("").status == omniflow::PathStatus::kNoPath);
  CHECK(plan(", unknown_near_blocked_min_cells: 1").status == omniflow::PathStatus::kNoPath);
  // Two cells needed: the speck has no disc of its own, and is passed beside. The faces keep
  // theirs but its rim (one face cell within 0.2 m): the path stays out of rows 2 and 8, three
  // face cells within 0.2 m of each.
  const omniflow::Path passed = plan(", unknown_near_blocked_min_cells: 2");
  REQUIRE(passed.status == omniflow::PathStatus::kValid);
  bool by_the_speck = false;
  for (const auto& w : passed.waypoints) {
    const int column = static_cast<int>(std::floor(w.x_m / 0.1));
    const int row = static_cast<int>(std::floor(w.z_m / 0.1));
    INFO("waypoint in column " << column << ", row " << row);
    if (column >= 4) CHECK((row >= 3 && row <= 7));
    CHECK_FALSE((column == 10 && row == 5));
    by_the_speck = by_the_speck || column == 10;
  }
  CHECK(by_the_speck);
}

TEST_CASE("a goal in an obstacle moves to the nearest plannable cell within the tolerance") {
  auto plan = [](const std::string& goal, const std::string& extra) {
    const auto outcome =
        omniflow::testing::run_graph(with_rows(graph("x_m: 0.05, z_m: 0.05", goal, extra)));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  // In the wall (column 5, row 1): refused without a tolerance.
  CHECK(plan("x_m: 0.55, z_m: 0.15", "").status == omniflow::PathStatus::kGoalBlocked);
  // With 0.1 m, the nearest free cell is a neighbour; the first in row order is west of it
  // (4, 1), as near as (6, 1) and (5, 0) is blocked.
  const omniflow::Path moved = plan("x_m: 0.55, z_m: 0.15", "goal_tolerance_m: 0.1");
  REQUIRE(moved.status == omniflow::PathStatus::kValid);
  CHECK(moved.waypoints.back().x_m == Approx(0.45));
  CHECK(moved.waypoints.back().z_m == Approx(0.15));
  // Inflated by 0.1 m the free cells are two columns away: out of a 0.15 m tolerance.
  CHECK(plan("x_m: 0.55, z_m: 0.15", "goal_tolerance_m: 0.15, inflation_radius_m: 0.1").status ==
        omniflow::PathStatus::kGoalBlocked);
  // A goal that is free is never moved.
  const omniflow::Path kept = plan("x_m: 0.25, z_m: 0.35", "goal_tolerance_m: 1.0");
  REQUIRE(kept.status == omniflow::PathStatus::kValid);
  CHECK(kept.waypoints.back().x_m == Approx(0.25));
  CHECK(kept.waypoints.back().z_m == Approx(0.35));
}

TEST_CASE("goal_approach_m leads toward a blocked or unreachable goal with status approach") {
  auto plan = [](const std::string& start, const std::string& goal, const std::string& extra) {
    const auto outcome = omniflow::testing::run_graph(with_rows(graph(start, goal, extra)));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  // Inflated by a cell, the wall takes columns 4-6 and closes the gap. The goal in it at (5, 1)
  // is out of a 0.15 m tolerance; the reachable cell nearest it is (3, 1), two cells off.
  const std::string inflated = "inflation_radius_m: 0.1, goal_tolerance_m: 0.15";
  for (const char* algorithm : {"astar", "jps", "dijkstra"}) {
    INFO(algorithm);
    const omniflow::Path toward =
        plan("x_m: 0.05, z_m: 0.05", "x_m: 0.55, z_m: 0.15",
             inflated + ", goal_approach_m: 1.0, algorithm: " + algorithm);
    REQUIRE(toward.status == omniflow::PathStatus::kApproach);
    CHECK(toward.waypoints.front().x_m == Approx(0.05));
    CHECK(toward.waypoints.back().x_m == Approx(0.35));
    CHECK(toward.waypoints.back().z_m == Approx(0.15));
  }
  // A free goal beyond the closed gap, (9, 0): the nearest reachable cell is (3, 0).
  const omniflow::Path around =
      plan("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", inflated + ", goal_approach_m: 1.0");
  REQUIRE(around.status == omniflow::PathStatus::kApproach);
  CHECK(around.waypoints.back().x_m == Approx(0.35));
  CHECK(around.waypoints.back().z_m == Approx(0.05));
  // Refused as before: without goal_approach_m; when the nearest reachable cell is beyond it
  // (two cells against 1.5); and when the start is that near already, closer than the tolerance
  // (0.15 m) to what it could reach.
  CHECK(plan("x_m: 0.05, z_m: 0.05", "x_m: 0.55, z_m: 0.15", inflated).status ==
        omniflow::PathStatus::kGoalBlocked);
  CHECK(plan("x_m: 0.05, z_m: 0.05", "x_m: 0.55, z_m: 0.15", inflated + ", goal_approach_m: 0.15")
            .status == omniflow::PathStatus::kGoalBlocked);
  CHECK(plan("x_m: 0.25, z_m: 0.15", "x_m: 0.55, z_m: 0.15", inflated + ", goal_approach_m: 1.0")
            .status == omniflow::PathStatus::kGoalBlocked);
  CHECK(plan("x_m: 0.15, z_m: 0.15", "x_m: 0.55, z_m: 0.15", inflated + ", goal_approach_m: 1.0")
            .status == omniflow::PathStatus::kApproach);
  // The range's top, 1000 m, reaches the whole grid and finds the same cell.
  const omniflow::Path far =
      plan("x_m: 0.05, z_m: 0.05", "x_m: 0.55, z_m: 0.15", inflated + ", goal_approach_m: 1000");
  REQUIRE(far.status == omniflow::PathStatus::kApproach);
  CHECK(far.waypoints.back().x_m == Approx(0.35));
}

TEST_CASE(
    "a start in an obstacle goes straight to the nearest plannable cell within the tolerance") {
  auto plan = [](const std::string& start, const std::string& extra) {
    const auto outcome =
        omniflow::testing::run_graph(with_rows(graph(start, "x_m: 0.95, z_m: 0.05", extra)));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  // In the wall (column 5, row 2): refused without a tolerance.
  CHECK(plan("x_m: 0.55, z_m: 0.25", "").status == omniflow::PathStatus::kStartBlocked);
  // With 0.1 m, the first of the nearest free cells in row order is west of it, (4, 2); from
  // there, down and through the gap.
  const omniflow::Path out = plan("x_m: 0.55, z_m: 0.25", "start_tolerance_m: 0.1");
  REQUIRE(out.status == omniflow::PathStatus::kValid);
  REQUIRE(out.waypoints.size() >= 3);
  CHECK(out.waypoints[0].x_m == Approx(0.55));  // the robot's own cell, in the wall
  CHECK(out.waypoints[0].z_m == Approx(0.25));
  CHECK(out.waypoints[1].x_m == Approx(0.45));  // then the nearest free cell
  CHECK(out.waypoints[1].z_m == Approx(0.25));
  CHECK(out.waypoints.back().x_m == Approx(0.95));
  // Beyond the tolerance (inflated, the free cells are two columns away): still refused.
  CHECK(plan("x_m: 0.55, z_m: 0.25", "start_tolerance_m: 0.15, inflation_radius_m: 0.1").status ==
        omniflow::PathStatus::kStartBlocked);
}

TEST_CASE("clearance_m keeps a path in the middle of a passage and needs astar or dijkstra") {
  // 20 x 9 cells of 0.1 m: walls along the first and last rows, start and goal beside one.
  std::string rows = std::string(20, '#');
  for (int r = 0; r < 7; ++r)
    rows += "/" + std::string(20, '.');
  rows += "/" + std::string(20, '#');
  auto corridor = [&](const std::string& extra) {
    std::string yaml = graph("x_m: 0.05, z_m: 0.15", "x_m: 1.95, z_m: 0.15", extra);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
    return omniflow::testing::run_graph(yaml);
  };
  auto farthest_from_the_wall = [](const omniflow::Path& path) {
    int row = 0;
    for (const auto& w : path.waypoints)
      row = std::max(row, static_cast<int>(std::floor(w.z_m / 0.1)));
    return row;
  };
  const auto hugging = corridor("algorithm: astar");
  REQUIRE(hugging.error.empty());
  const omniflow::Path& beside = hugging.paths.at("planner.path").back();
  REQUIRE(beside.status == omniflow::PathStatus::kValid);
  CHECK(farthest_from_the_wall(beside) == 1);
  CHECK(beside.length_m == Approx(1.9));
  for (const char* algorithm : {"astar", "dijkstra"}) {
    INFO(algorithm);
    // Rows 1-3 and 5-7 lie within 0.35 m of a wall: row 4 is the middle, out of the band.
    const auto centred =
        corridor(std::string("algorithm: ") + algorithm + ", clearance_m: 0.35, clearance_cost: 1");
    REQUIRE(centred.error.empty());
    const omniflow::Path& middle = centred.paths.at("planner.path").back();
    REQUIRE(middle.status == omniflow::PathStatus::kValid);
    CHECK(farthest_from_the_wall(middle) == 4);
    CHECK(middle.length_m > 1.9);  // the length of the path, not its cost
    CHECK(middle.length_m < 2.5);
  }
  // The ranges' edges: no extra cost, or a band that covers every cell, leave the shortest path
  // (the band then costs every path alike); the largest cost still leaves a path.
  for (const char* edge : {"clearance_m: 0.35, clearance_cost: 0", "clearance_m: 100",
                           "clearance_m: 0.35, clearance_cost: 1000"}) {
    INFO(edge);
    const auto outcome = corridor(std::string("algorithm: astar, ") + edge);
    REQUIRE(outcome.error.empty());
    const omniflow::Path& path = outcome.paths.at("planner.path").back();
    REQUIRE(path.status == omniflow::PathStatus::kValid);
    if (std::string(edge).find("1000") == std::string::npos) {
      CHECK(path.length_m == Approx(1.9));
    } else {
      CHECK(farthest_from_the_wall(path) == 4);
    }
  }
  const auto refused = corridor("algorithm: jps, clearance_m: 0.3");
  CHECK_THAT(refused.error, Catch::Contains("clearance_m needs astar or dijkstra"));
}

namespace {
// A robot that stands still at the west end of a 10 x 5 grid, with the goal at the east end sent
// once, and the controller's status fed back: the map changes at 0.2 s to `after`.
std::string changing_map_graph(
    const std::string& after, double robot_x_m = 0.05, const std::string& planner = "rate_hz: 100",
    bool tracking = true, const std::string& params = "",
    const std::string& free = "........../........../........../........../..........") {
  return R"(
scheduler: {base_rate_hz: 100, duration_s: 0.5}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 10, deadline_s: 0,
     params: {rows: ")" +
         free + R"(", rows_after: ")" + after + R"(", change_at_s: 0.2, resolution_m: 0.1}}
  - {name: here, plugin: pose_source, rate_hz: 100, deadline_s: 0,
     params: {x_m: )" +
         std::to_string(robot_x_m) + R"(, z_m: 0.25}}
  - {name: goal, plugin: pose_source, rate_hz: 1, deadline_s: 0, params: {x_m: 0.95, z_m: 0.25}}
  - {name: planner, plugin: planner, )" +
         planner + R"(, deadline_s: 0,
     params: {replan_blocked_path: true, inflation_radius_m: 0.1)" +
         params + R"(}}
  - {name: controller, plugin: omni_controller, rate_hz: 100, deadline_s: 0,
     params: {wheel_radius_m: 0.05, max_wheel_speed_rad_per_s: 20.0}}
connections:
  - map.grid -> planner.grid
  - here.pose -> planner.pose
  - goal.pose -> planner.goal
  - planner.path -> controller.path
  - here.pose -> controller.pose
)" + (tracking ? "  - {from: controller.status, to: planner.tracking, delay: true}\n" : "");
}
}  // namespace

TEST_CASE("replan_blocked_path plans again when a new map blocks the path ahead") {
  // A crate beside the straight path, in row 3: its inflation takes row 2, the path's row.
  const std::string crate = "........../........../........../....###.../..........";
  const auto outcome = omniflow::testing::run_graph(changing_map_graph(crate));
  REQUIRE(outcome.error.empty());
  const auto& paths = outcome.paths.at("planner.path");
  // One plan for the goal, one for the new map; none at the releases between.
  REQUIRE(paths.size() == 2);
  CHECK(paths[0].header.stamp_ns < 200'000'000);
  CHECK(paths[1].header.stamp_ns >= 200'000'000);
  CHECK(paths[1].header.sequence_number == paths[0].header.sequence_number);  // the same goal
  REQUIRE(paths[1].status == omniflow::PathStatus::kValid);
  for (const auto& w : paths[0].waypoints)
    CHECK(w.z_m == Approx(0.25));
  bool around = false;
  for (const auto& w : paths[1].waypoints) {
    const int column = static_cast<int>(std::floor(w.x_m / 0.1));
    const int row = static_cast<int>(std::floor(w.z_m / 0.1));
    CHECK(!(row >= 2 && column >= 3 && column <= 7));  // out of the crate's inflation
    around |= row < 2;
  }
  CHECK(around);
  // The controller took the new path: its status names it, from its first waypoint.
  const auto& status = outcome.tracking.at("controller.status").back();
  CHECK(status.path_sequence == paths[1].header.sequence_number);
}

TEST_CASE("replan_blocked_path leaves a path alone for an obstacle where the robot already is") {
  // The same crate, but the robot stands beside it (within the inflation radius and a cell):
  // a new plan would start there too.
  const std::string crate = "........../........../........../....###.../..........";
  const auto beside = omniflow::testing::run_graph(changing_map_graph(crate, 0.45));
  REQUIRE(beside.error.empty());
  CHECK(beside.paths.at("planner.path").size() == 1);
  // A map that changes away from the path asks for nothing either.
  const std::string far = ".........#/........../........../........../..........";
  const auto elsewhere = omniflow::testing::run_graph(changing_map_graph(far));
  REQUIRE(elsewhere.error.empty());
  CHECK(elsewhere.paths.at("planner.path").size() == 1);
  // Nor does any map without the controller's progress to say what lies ahead.
  const auto blind =
      omniflow::testing::run_graph(changing_map_graph(crate, 0.05, "rate_hz: 100", false));
  REQUIRE(blind.error.empty());
  CHECK(blind.paths.at("planner.path").size() == 1);
}

TEST_CASE("replan_blocked_path needs a planner at a rate") {
  const auto outcome = omniflow::testing::run_graph(changing_map_graph(
      "........../........../........../........../..........", 0.05, "trigger: goal"));
  CHECK_THAT(outcome.error,
             Catch::Contains("replan_blocked_path needs the planner to run at a rate"));
}

TEST_CASE(
    "replan_blocked_path looks only replan_lookahead_m ahead and not at the goal's tolerance") {
  // The crate's inflation takes cells 4-6 of the path's row. The robot stands on O_0, so the
  // controller's target is O_1 (x = 0.15): 0.2 m on reaches cell 3 and 0.3 m cell 4.
  const std::string crate = "........../........../........../....###.../..........";
  auto paths = [](const std::string& after, const std::string& params) {
    const auto outcome =
        omniflow::testing::run_graph(changing_map_graph(after, 0.05, "rate_hz: 100", true, params));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").size();
  };
  CHECK(paths(crate, ", replan_lookahead_m: 0.2") == 1);
  CHECK(paths(crate, ", replan_lookahead_m: 0.3") == 2);
  CHECK(paths(crate, ", replan_lookahead_m: 0") == 2);  // 0: to the goal
  // A crate beside the goal (x = 0.95) inflates cells 6 and 7 of the path, 0.3 and 0.2 m from
  // it: inside a goal tolerance of 0.35 m it is the goal's to move, inside 0.1 m it is not.
  const std::string by_goal = "........../........../........../......##../..........";
  CHECK(paths(by_goal, ", goal_tolerance_m: 0.35") == 1);
  CHECK(paths(by_goal, ", goal_tolerance_m: 0.1") == 2);
}

TEST_CASE("replan_blocked_path plans to a goal it was approaching once a new map frees it") {
  // The goal's cell (9, 2) and its neighbour (8, 2) are blocked until 0.2 s; the approach leads
  // to (9, 0), the first in row order of the two reachable cells two cells from it.
  const std::string goal_blocked = "........../........../........##/........../..........";
  const std::string params = ", goal_approach_m: 1.0";
  const auto freed = omniflow::testing::run_graph(
      changing_map_graph("........../........../........../........../..........", 0.05,
                         "rate_hz: 100", true, params, goal_blocked));
  REQUIRE(freed.error.empty());
  const auto& paths = freed.paths.at("planner.path");
  REQUIRE(paths.size() == 2);
  REQUIRE(paths[0].status == omniflow::PathStatus::kApproach);
  CHECK(paths[0].waypoints.back().x_m == Approx(0.95));
  CHECK(paths[0].waypoints.back().z_m == Approx(0.05));
  CHECK(paths[1].header.stamp_ns >= 200'000'000);
  CHECK(paths[1].header.sequence_number == paths[0].header.sequence_number);
  REQUIRE(paths[1].status == omniflow::PathStatus::kValid);
  CHECK(paths[1].waypoints.back().x_m == Approx(0.95));
  CHECK(paths[1].waypoints.back().z_m == Approx(0.25));
  // A map that leaves the goal blocked (and the approach clear) asks for nothing.
  const auto kept = omniflow::testing::run_graph(
      changing_map_graph("#........./........../........##/........../..........", 0.05,
                         "rate_hz: 100", true, params, goal_blocked));
  REQUIRE(kept.error.empty());
  CHECK(kept.paths.at("planner.path").size() == 1);
}

TEST_CASE("simplify_path sends the turns only, and no line of it crosses an obstacle") {
  // In the open: the staircase from one corner to the far side is one straight line.
  auto run = [](const std::string& rows, const std::string& params) {
    std::string yaml = graph("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.35", params);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
    const auto outcome = omniflow::testing::run_graph(yaml);
    REQUIRE(outcome.error.empty());
    const omniflow::Path path = outcome.paths.at("planner.path").back();
    REQUIRE(path.status == omniflow::PathStatus::kValid);
    return path;
  };
  const std::string free = "........../........../........../........../..........";
  const omniflow::Path straight = run(free, "simplify_path: true");
  REQUIRE(straight.waypoints.size() == 2);
  CHECK(straight.waypoints.front().x_m == Approx(0.05));
  CHECK(straight.waypoints.back().x_m == Approx(0.95));
  CHECK(straight.waypoints.back().z_m == Approx(0.35));
  CHECK(straight.waypoints.front().theta_rad == Approx(std::atan2(0.3, 0.9)));
  const omniflow::Path staircase = run(free, "");
  CHECK(staircase.waypoints.size() == 10);
  CHECK(staircase.length_m == Approx(straight.length_m));  // the length is the search's

  // Round the wall through its gap: fewer waypoints, the same ends, and every segment's cells
  // (sampled finely) off the wall.
  const omniflow::Path around = run(kRows, "simplify_path: true");
  const omniflow::Path cells = run(kRows, "");
  CHECK(around.waypoints.size() < cells.waypoints.size());
  CHECK(around.waypoints.size() >= 3);
  CHECK(around.waypoints.front().x_m == Approx(cells.waypoints.front().x_m));
  CHECK(around.waypoints.back().x_m == Approx(cells.waypoints.back().x_m));
  for (std::size_t k = 0; k + 1 < around.waypoints.size(); ++k) {
    const auto& a = around.waypoints[k];
    const auto& b = around.waypoints[k + 1];
    CHECK(a.theta_rad == Approx(std::atan2(b.z_m - a.z_m, b.x_m - a.x_m)));
    for (int i = 0; i <= 100; ++i) {
      const double x = a.x_m + (b.x_m - a.x_m) * i / 100.0;
      const double z = a.z_m + (b.z_m - a.z_m) * i / 100.0;
      const int column = static_cast<int>(std::floor(x / 0.1));
      const int row = static_cast<int>(std::floor(z / 0.1));
      CHECK(!(column == 5 && row < 4));
    }
  }
}

TEST_CASE("replan_blocked_path with simplify_path checks the cells between the waypoints") {
  // The straight path is two waypoints; the crate's inflation lies between them.
  const std::string crate = "........../........../........../....###.../..........";
  const auto outcome = omniflow::testing::run_graph(
      changing_map_graph(crate, 0.05, "rate_hz: 100", true, ", simplify_path: true"));
  REQUIRE(outcome.error.empty());
  const auto& paths = outcome.paths.at("planner.path");
  REQUIRE(paths.size() == 2);
  CHECK(paths[0].waypoints.size() == 2);
  CHECK(paths[1].waypoints.size() > 2);
}

TEST_CASE("replan_blocked_path waits replan_min_interval_s after the path it sent last") {
  const std::string crate = "........../........../........../....###.../..........";
  auto paths = [&](const std::string& params) {
    const auto outcome =
        omniflow::testing::run_graph(changing_map_graph(crate, 0.05, "rate_hz: 100", true, params));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path");
  };
  // The goal's path at t = 0 and the crate at 0.2 s: a re-plan at 0.2 s without a wait, at
  // 0.25 s with one of 0.25 s (the map of 0.2 s, looked at once the wait is over), none within
  // the run's 0.5 s with one of 1 s.
  const auto at_once = paths("");
  REQUIRE(at_once.size() == 2);
  CHECK(at_once[1].header.stamp_ns < 250'000'000);
  const auto waited = paths(", replan_min_interval_s: 0.25");
  REQUIRE(waited.size() == 2);
  CHECK(waited[1].header.stamp_ns >= 250'000'000);
  CHECK(paths(", replan_min_interval_s: 1.0").size() == 1);
}

TEST_CASE("the footprint blocks every cell whose centre lies outside it") {
  auto plan = [](const std::string& footprint) {
    const auto outcome = omniflow::testing::run_graph(
        with_rows(graph("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", footprint)));
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  // The wall's gap is row 4, centre z = 0.45: a footprint to z = 0.45 keeps it, to 0.44 not.
  const omniflow::Path kept = plan(
      "footprint_min_x_m: 0, footprint_min_z_m: 0, footprint_max_x_m: 1, footprint_max_z_m: "
      "0.45");
  CHECK(kept.status == omniflow::PathStatus::kValid);
  CHECK(plan("footprint_min_x_m: 0, footprint_min_z_m: 0, footprint_max_x_m: 1, "
             "footprint_max_z_m: 0.44")
            .status == omniflow::PathStatus::kNoPath);
  // A start outside it is in an obstacle; no footprint (all four 0) is the map alone.
  CHECK(plan("footprint_min_x_m: 0.1, footprint_min_z_m: 0, footprint_max_x_m: 1, "
             "footprint_max_z_m: 1")
            .status == omniflow::PathStatus::kStartBlocked);
  const omniflow::Path unbounded = plan("");
  CHECK(unbounded.status == omniflow::PathStatus::kValid);
  CHECK(unbounded.length_m == Approx(kept.length_m));
  // A footprint given on one axis only is empty on the other: refused, not ignored.
  const auto outcome = omniflow::testing::run_graph(
      with_rows(graph("x_m: 0.05, z_m: 0.05", "x_m: 0.95, z_m: 0.05", "footprint_max_x_m: 1")));
  CHECK(outcome.error.find("footprint") != std::string::npos);
  CHECK(outcome.error.find("empty") != std::string::npos);
}

TEST_CASE("look_past_specks_max_cells leads up to a speck that seals the map and no further") {
  // 20 x 8 cells of 0.1 m: a wall in column 10, rows 0-3 (4 cells), and one speck in its gap at
  // (10, 6). Inflated by a cell, column 10 is blocked in every row: the map is sealed.
  const auto rows = [](bool second_speck_cell) {
    std::string r;
    for (int row = 0; row < 8; ++row) {
      std::string line(20, '.');
      if (row <= 3 || row == 6 || (second_speck_cell && row == 7)) line[10] = '#';
      r += (row > 0 ? "/" : "") + line;
    }
    return r;
  };
  auto plan = [&](const std::string& start, const std::string& extra, bool two_cells = false,
                  const std::string& goal = "x_m: 1.75, z_m: 0.15") {
    std::string yaml = graph(start, goal, "inflation_radius_m: 0.1, " + extra);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows(two_cells));
    const auto outcome = omniflow::testing::run_graph(yaml);
    REQUIRE(outcome.error.empty());
    return outcome.paths.at("planner.path").back();
  };
  // Free on the whole map: more than a cell (the inflation) from the wall and the speck.
  const auto free_on_map = [](const omniflow::Waypoint& w) {
    const int column = static_cast<int>(std::floor(w.x_m / 0.1));
    const int row = static_cast<int>(std::floor(w.z_m / 0.1));
    for (int r = 0; r < 8; ++r) {
      if (r > 3 && r != 6) continue;
      if (std::hypot(column - 10, row - r) <= 1.0 + 1e-9) return false;
    }
    return true;
  };
  const std::string start = "x_m: 0.25, z_m: 0.15";
  CHECK(plan(start, "").status == omniflow::PathStatus::kNoPath);
  CHECK(plan(start, "look_past_specks_max_cells: 0").status == omniflow::PathStatus::kNoPath);
  for (const char* algorithm : {"astar", "jps", "dijkstra"}) {
    INFO(algorithm);
    const omniflow::Path look =
        plan(start, std::string("look_past_specks_max_cells: 1, algorithm: ") + algorithm);
    REQUIRE(look.status == omniflow::PathStatus::kApproach);
    REQUIRE(look.waypoints.size() >= 2);
    CHECK(look.waypoints.front().x_m == Approx(0.25));
    for (std::size_t k = 0; k < look.waypoints.size(); ++k) {
      const auto& w = look.waypoints[k];
      CHECK(free_on_map(w));
      if (k == 0) continue;
      // No corner of the map's blocked cells cut on a diagonal step either.
      const auto& before = look.waypoints[k - 1];
      CHECK(free_on_map({w.x_m, before.z_m, 0.0}));
      CHECK(free_on_map({before.x_m, w.z_m, 0.0}));
    }
    // It heads for the gap: its end is west of the wall, nearer the speck than the start, and a
    // step (the inflation radius, backed off) short of the first cell the map blocks.
    const auto& end = look.waypoints.back();
    CHECK(end.x_m < 1.0);
    CHECK(std::hypot(end.x_m - 1.05, end.z_m - 0.65) < std::hypot(0.25 - 1.05, 0.15 - 0.65));
    CHECK(std::hypot(end.x_m - 1.05, end.z_m - 0.65) > 0.1 * std::sqrt(2.0));
  }
  // A speck of two cells is one only from 2 up; the range's top leaves the wall out too, and
  // still sends nothing the map blocks.
  CHECK(plan(start, "look_past_specks_max_cells: 1", true).status == omniflow::PathStatus::kNoPath);
  CHECK(plan(start, "look_past_specks_max_cells: 2", true).status ==
        omniflow::PathStatus::kApproach);
  const omniflow::Path everything = plan(start, "look_past_specks_max_cells: 1000000");
  REQUIRE(everything.status == omniflow::PathStatus::kApproach);
  for (const auto& w : everything.waypoints)
    CHECK(free_on_map(w));
  // A robot already at the speck's inflation has nothing nearer to look from: refused.
  CHECK(plan("x_m: 0.85, z_m: 0.55", "look_past_specks_max_cells: 1").status ==
        omniflow::PathStatus::kNoPath);
  // A goal the map lets the robot reach is planned as without the parameter.
  const std::string west = "x_m: 0.55, z_m: 0.75";
  const omniflow::Path plain = plan(start, "", false, west);
  const omniflow::Path with = plan(start, "look_past_specks_max_cells: 1", false, west);
  REQUIRE(plain.status == omniflow::PathStatus::kValid);
  CHECK(with.status == omniflow::PathStatus::kValid);
  CHECK(with.waypoints.size() == plain.waypoints.size());
  CHECK(with.length_m == Approx(plain.length_m));
}

TEST_CASE("look_past_specks_min_detour_m looks at a speck that makes a detour once a goal") {
  // 20 x 14 cells of 0.1 m: a wall in column 10, rows 0-9, with a gap at rows 3-5 that one speck
  // (row 4) closes once inflated by a cell. The way round, over the wall's end at row 9, is open:
  // some 0.7 m longer than the 1.5 m through the gap.
  std::string rows;
  for (int row = 0; row < 14; ++row) {
    std::string line(20, '.');
    if (row <= 2 || row == 4 || (row >= 6 && row <= 9)) line[10] = '#';
    rows += (row > 0 ? "/" : "") + line;
  }
  auto run = [&](const std::string& extra) {
    std::string yaml = graph("x_m: 0.25, z_m: 0.45", "x_m: 1.75, z_m: 0.45",
                             "inflation_radius_m: 0.1, look_past_specks_max_cells: 1, " + extra);
    const auto at = yaml.find("rows: \"");
    yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
    return omniflow::testing::run_graph(yaml);
  };
  const auto free_on_map = [](const omniflow::Waypoint& w) {
    const int column = static_cast<int>(std::floor(w.x_m / 0.1));
    const int row = static_cast<int>(std::floor(w.z_m / 0.1));
    for (const int r : {0, 1, 2, 4, 6, 7, 8, 9}) {
      if (std::hypot(column - 10, row - r) <= 1.0 + 1e-9) return false;
    }
    return true;
  };
  const auto goes_round = [](const omniflow::Path& path) {
    for (const auto& w : path.waypoints) {
      if (w.z_m > 1.05) return true;
    }
    return false;
  };
  const auto plain = run("");
  REQUIRE(plain.error.empty());
  const omniflow::Path round = plain.paths.at("planner.path").front();
  REQUIRE(round.status == omniflow::PathStatus::kValid);
  CHECK(goes_round(round));
  for (const char* algorithm : {"astar", "jps", "dijkstra"}) {
    INFO(algorithm);
    const auto looked =
        run(std::string("look_past_specks_min_detour_m: 0.5, algorithm: ") + algorithm);
    REQUIRE(looked.error.empty());
    const auto& paths = looked.paths.at("planner.path");
    REQUIRE(paths.size() >= 2);
    // The first plan leads toward the gap, on cells the whole map leaves free...
    const omniflow::Path& look = paths.front();
    REQUIRE(look.status == omniflow::PathStatus::kApproach);
    REQUIRE(look.waypoints.size() >= 2);
    CHECK_FALSE(goes_round(look));
    for (const auto& w : look.waypoints)
      CHECK(free_on_map(w));
    const auto& end = look.waypoints.back();
    CHECK(end.x_m < 1.0);
    CHECK(std::hypot(end.x_m - 1.05, end.z_m - 0.45) < std::hypot(0.25 - 1.05, 0.45 - 0.45));
    // ...and the goal asked again (the source repeats it) gets the way round: one look a goal.
    const omniflow::Path& again = paths.back();
    CHECK(again.status == omniflow::PathStatus::kValid);
    CHECK(again.length_m == Approx(round.length_m));
  }
  // A detour shorter than the parameter is taken as it is.
  const auto short_detour = run("look_past_specks_min_detour_m: 5");
  REQUIRE(short_detour.error.empty());
  const omniflow::Path kept = short_detour.paths.at("planner.path").front();
  CHECK(kept.status == omniflow::PathStatus::kValid);
  CHECK(kept.length_m == Approx(round.length_m));
  // Without look_past_specks_max_cells there is no speck to look at: refused at configure.
  std::string yaml =
      graph("x_m: 0.25, z_m: 0.45", "x_m: 1.75, z_m: 0.45", "look_past_specks_min_detour_m: 0.5");
  const auto at = yaml.find("rows: \"");
  yaml.replace(at + 7, yaml.find('"', at + 7) - at - 7, rows);
  const auto refused = omniflow::testing::run_graph(yaml);
  CHECK(refused.error.find("look_past_specks_min_detour_m needs look_past_specks_max_cells") !=
        std::string::npos);
}
