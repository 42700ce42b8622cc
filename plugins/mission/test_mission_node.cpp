// The mission node with the planner and the tracker: a goal with no path on a map that changes
// (no_path_retry_s).
#include <filesystem>
#include <fstream>
#include <string>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {
/// A robot standing at (0.05, 0.25) and one goal at (0.85, 0.25) on a 10 x 5 map of 0.1 m
/// cells. The goal's cells are blocked until 0.3 s, free after (a false obstacle that the next
/// maps clear), or for good with `clears` false.
std::string graph(const std::filesystem::path& goals, const std::string& mission_params,
                  bool clears = true) {
  const std::string blocked = "........../........../.......###/.......###/.......###";
  const std::string open = "........../........../........../........../..........";
  return R"(
scheduler: {base_rate_hz: 100, duration_s: 1.0}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 10, deadline_s: 0,
     params: {rows: ")" +
         blocked + R"(", rows_after: ")" + (clears ? open : blocked) +
         R"(", change_at_s: 0.3, resolution_m: 0.1}}
  - {name: here, plugin: pose_source, rate_hz: 100, deadline_s: 0, params: {x_m: 0.05, z_m: 0.25}}
  - {name: mission, plugin: mission, rate_hz: 100, deadline_s: 0,
     params: {goals: )" +
         goals.string() + ", report_png: \"\"" + mission_params + R"(}}
  - {name: planner, plugin: planner, trigger: goal, deadline_s: 0}
  - {name: controller, plugin: omni_controller, rate_hz: 100, deadline_s: 0,
     params: {wheel_radius_m: 0.05, max_wheel_speed_rad_per_s: 20.0}}
connections:
  - map.grid -> planner.grid
  - here.pose -> planner.pose
  - mission.goal -> planner.goal
  - planner.path -> controller.path
  - {from: planner.path, to: mission.path, delay: true}
  - here.pose -> controller.pose
  - here.pose -> mission.estimate
  - {from: controller.status, to: mission.status, delay: true}
)";
}

std::filesystem::path goal_file() {
  const auto dir = omniflow::testing::make_temp_dir("mission-no-path");
  const auto goals = dir / "goals.yaml";
  std::ofstream(goals) << "goals:\n  - {name: beyond, x_m: 0.85, z_m: 0.25}\n";
  return goals;
}
}  // namespace

TEST_CASE("without no_path_retry_s the first no-path answer gives the goal up") {
  const auto goals = goal_file();
  const auto outcome = omniflow::testing::run_graph(graph(goals, ""));
  CHECK_THAT(outcome.error, Catch::Contains("1 goal(s) given up"));
  const auto& paths = outcome.paths.at("planner.path");
  REQUIRE(paths.size() == 1);
  CHECK(paths[0].status == omniflow::PathStatus::kGoalBlocked);
  CHECK(paths[0].header.stamp_ns < 300'000'000);
  std::filesystem::remove_all(goals.parent_path());
}

TEST_CASE("no_path_retry_s asks again until a map clears the goal") {
  const auto goals = goal_file();
  const auto outcome =
      omniflow::testing::run_graph(graph(goals, ", no_path_retry_s: 0.1, max_replans: 10"));
  // The robot stands still, so the run ends at its duration with the goal under way.
  CHECK(outcome.error.empty());
  const auto& paths = outcome.paths.at("planner.path");
  REQUIRE(paths.size() >= 3);
  for (std::size_t k = 0; k + 1 < paths.size(); ++k) {
    CHECK(paths[k].status == omniflow::PathStatus::kGoalBlocked);
    CHECK(paths[k].header.stamp_ns < 400'000'000);  // the map changes at 0.3 s, seen by 0.4 s
    // Each answer is to a new request, at least no_path_retry_s after the last answer.
    CHECK(paths[k + 1].header.sequence_number == paths[k].header.sequence_number + 1);
    CHECK(paths[k + 1].header.stamp_ns - paths[k].header.stamp_ns >= 100'000'000);
  }
  CHECK(paths.back().status == omniflow::PathStatus::kValid);
  const auto& status = outcome.tracking.at("controller.status");
  CHECK(status.back().state == omniflow::TrackingState::kTranslating);
  std::filesystem::remove_all(goals.parent_path());
}

TEST_CASE("no_path_retry_s asks at most max_replans more times then gives the goal up") {
  const auto goals = goal_file();
  const auto outcome = omniflow::testing::run_graph(
      graph(goals, ", no_path_retry_s: 0.05, max_replans: 3", /*clears=*/false));
  CHECK_THAT(outcome.error, Catch::Contains("1 goal(s) given up"));
  const auto& paths = outcome.paths.at("planner.path");
  CHECK(paths.size() == 4);  // the first answer and three re-plans
  for (const auto& p : paths)
    CHECK(p.status == omniflow::PathStatus::kGoalBlocked);
  std::string output;
  const auto file = omniflow::testing::write_graph(
      graph(goals, ", no_path_retry_s: 0.05, max_replans: 3", false), "mission-no-path");
  CHECK(omniflow::testing::run_cli("run -q " + file.string(), output) != 0);
  CHECK_THAT(output,
             Catch::Contains("no path (the goal is in an obstacle) after") &&
                 Catch::Contains("3 re-plan(s) (3 after no path: the goal is in an obstacle)"));
  std::filesystem::remove_all(goals.parent_path());
}

namespace {
/// A robot that drives (robot_sim, no slip) from (0.15, 0.25) toward a goal at (1.85, 0.25) on a
/// 20 x 5 map of 0.1 m cells whose east end (columns 15-19) is blocked until `clears_at_s`: a
/// false obstacle round the goal that a closer look removes, or one that stays.
std::string approach_graph(const std::filesystem::path& goals, const std::string& planner_params,
                           double clears_at_s) {
  const std::string blocked =
      "...............#####/...............#####/...............#####/...............#####/"
      "...............#####";
  const std::string open =
      "..................../..................../..................../..................../"
      "....................";
  return R"(
scheduler: {base_rate_hz: 1000, duration_s: 30.0}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 10, deadline_s: 0,
     params: {rows: ")" +
         blocked + R"(", rows_after: ")" + open + R"(", change_at_s: )" +
         std::to_string(clears_at_s) + R"(, resolution_m: 0.1}}
  - {name: robot, plugin: robot_sim, rate_hz: 1000, deadline_s: 0,
     params: {start_x_m: 0.15, start_z_m: 0.25, slip_stddev: 0.0, pose_rate_hz: 0}}
  - {name: mission, plugin: mission, rate_hz: 100, deadline_s: 0,
     params: {goals: )" +
         goals.string() + R"(, report_png: ""}}
  - {name: planner, plugin: planner, trigger: goal, deadline_s: 0,
     params: {)" +
         planner_params + R"(}}
  - {name: controller, plugin: omni_controller, rate_hz: 100, deadline_s: 0}
connections:
  - map.grid -> planner.grid
  - robot.true_pose -> planner.pose
  - mission.goal -> planner.goal
  - planner.path -> controller.path
  - {from: planner.path, to: mission.path, delay: true}
  - robot.true_pose -> controller.pose
  - robot.true_pose -> mission.estimate
  - {from: controller.command, to: robot.command, delay: true}
  - {from: controller.status, to: mission.status, delay: true}
)";
}

std::filesystem::path approach_goal_file() {
  const auto dir = omniflow::testing::make_temp_dir("mission-approach");
  const auto goals = dir / "goals.yaml";
  std::ofstream(goals) << "goals:\n  - {name: east, x_m: 1.85, z_m: 0.25}\n";
  return goals;
}
}  // namespace

TEST_CASE("an approach toward a blocked goal is not its arrival and the mission asks again there") {
  const auto goals = approach_goal_file();
  // Cleared while the robot approaches: the request at the approach's end finds the goal.
  const auto cleared = omniflow::testing::run_graph(
      approach_graph(goals, "goal_approach_m: 1.0, goal_tolerance_m: 0.2", 2.0));
  CHECK(cleared.error.empty());
  const auto& paths = cleared.paths.at("planner.path");
  REQUIRE(paths.size() == 2);
  CHECK(paths[0].status == omniflow::PathStatus::kApproach);
  REQUIRE_FALSE(paths[0].waypoints.empty());
  // The reachable cell nearest the goal: column 14, in the goal's row.
  CHECK(paths[0].waypoints.back().x_m == Approx(1.45));
  CHECK(paths[0].waypoints.back().z_m == Approx(0.25));
  CHECK(paths[1].status == omniflow::PathStatus::kValid);
  CHECK(paths[1].header.sequence_number == paths[0].header.sequence_number + 1);
  CHECK(paths[1].waypoints.back().x_m == Approx(1.85));
  // It stays: the robot's end of the approach is where the mission asks, and the goal is given
  // up only then, with the reason.
  std::string output;
  const auto file = omniflow::testing::write_graph(
      approach_graph(goals, "goal_approach_m: 1.0, goal_tolerance_m: 0.2", 1e6),
      "mission-approach");
  CHECK(omniflow::testing::run_cli("run -q " + file.string(), output) != 0);
  CHECK_THAT(output, Catch::Contains("no path (the goal is in an obstacle) after") &&
                         Catch::Contains("1 re-plan(s) (1 at the end of an approach toward it"));
  // Without goal_approach_m the first answer gives it up where the robot stands.
  const auto refused =
      omniflow::testing::run_graph(approach_graph(goals, "goal_tolerance_m: 0.2", 2.0));
  CHECK_THAT(refused.error, Catch::Contains("1 goal(s) given up"));
  REQUIRE(refused.paths.at("planner.path").size() == 1);
  CHECK(refused.paths.at("planner.path")[0].status == omniflow::PathStatus::kGoalBlocked);
  std::filesystem::remove_all(goals.parent_path());
}
