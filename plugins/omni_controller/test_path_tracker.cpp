// Fig. 4 in closed loop with an ideal omni base (the pose integrates the commanded twist):
// straight runs without stopping, rotation in place at turns, arrival, re-plan requests.
#include <cmath>
#include <cstdint>
#include <numbers>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

#include "acceleration_limit.hpp"
#include "omniflow/planar_geometry.hpp"
#include "path_tracker.hpp"

using omniflow::TrackingState;
using omniflow::Waypoint;
using omniflow::control::AccelerationLimit;
using omniflow::control::PathTracker;
using omniflow::control::TrackerCommand;
using omniflow::control::TrackerParameters;

namespace {

struct Base {
  double x = 0.0, z = 0.0, theta = 0.0;
  void apply(const TrackerCommand& command, double dt) {
    const auto v =
        omniflow::world_from_robot(theta, {command.twist.vx_m_per_s, command.twist.vz_m_per_s});
    x += v.x * dt;
    z += v.z * dt;
    theta = omniflow::wrap_angle(theta + command.twist.omega_rad_per_s * dt);
  }
};

struct Run {
  std::vector<TrackerCommand> commands;
  Base end;
};

Run drive(PathTracker& tracker, Base base, int steps, double dt = 0.01) {
  Run run;
  for (int k = 0; k < steps; ++k) {
    const TrackerCommand command = tracker.update(base.x, base.z, base.theta);
    run.commands.push_back(command);
    base.apply(command, dt);
    if (command.state == TrackingState::kGoalReached) break;
  }
  run.end = base;
  return run;
}

/// A grid of 0.1 m cells, `width` wide, from its cells row by row.
omniflow::OccupancyGrid grid_of(std::uint32_t width, std::vector<std::uint8_t> values) {
  omniflow::OccupancyGrid grid;
  grid.width_cells = width;
  grid.height_cells = static_cast<std::uint32_t>(values.size()) / width;
  grid.resolution_m = 0.1;
  grid.cells = std::move(values);
  return grid;
}

std::vector<Waypoint> cells(const std::vector<std::pair<double, double>>& centres) {
  std::vector<Waypoint> path;
  for (auto [x, z] : centres)
    path.push_back({x, z, 0.0});
  return path;
}

}  // namespace

TEST_CASE("a straight path is driven at kp1 without stopping, and ends inside radius r") {
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  std::vector<Waypoint> path;
  for (int i = 0; i < 11; ++i)
    path.push_back({0.05 + 0.1 * i, 0.05, 0.0});
  tracker.set_path(path);
  const Run run = drive(tracker, {0.05, 0.05, 0.0}, 2000);
  REQUIRE(run.commands.back().state == TrackingState::kGoalReached);
  for (const auto& c : run.commands)
    CHECK(c.state != TrackingState::kRotating);
  // Mid-way it moves forward at kp1 with no turn.
  const TrackerCommand& middle = run.commands[run.commands.size() / 3];
  CHECK(middle.twist.vx_m_per_s == Approx(0.3));
  CHECK(middle.twist.vz_m_per_s == Approx(0.0).margin(1e-12));
  CHECK(std::hypot(run.end.x - 1.05, run.end.z - 0.05) <= parameters.arrival_radius_m);
  // 1 m at 0.3 m/s plus the slow approach: between 3.3 s and 5 s.
  const double seconds = static_cast<double>(run.commands.size()) * 0.01;
  CHECK(seconds > 3.3);
  CHECK(seconds < 5.0);
}

TEST_CASE("at a turn the robot rotates in place toward the next cell, then goes on") {
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  tracker.set_path(cells({{0.05, 0.05}, {0.15, 0.05}, {0.25, 0.05}, {0.25, 0.15}, {0.25, 0.25}}));
  const Run run = drive(tracker, {0.05, 0.05, 0.0}, 5000);
  REQUIRE(run.commands.back().state == TrackingState::kGoalReached);
  bool rotated = false;
  for (const auto& c : run.commands) {
    if (c.state != TrackingState::kRotating) continue;
    rotated = true;
    CHECK(c.waypoint_index == 2);  // only at the corner O_2
    CHECK(c.twist.vx_m_per_s == 0.0);
    CHECK(c.twist.vz_m_per_s == 0.0);
    CHECK(c.twist.omega_rad_per_s > 0.0);  // +90 degrees, counter-clockwise
    CHECK(c.distance_to_target_m <= parameters.arrival_radius_m + 0.003);
  }
  CHECK(rotated);
  CHECK(std::abs(run.end.theta - std::numbers::pi / 2) <= parameters.heading_tolerance_rad + 0.01);
  CHECK(std::hypot(run.end.x - 0.25, run.end.z - 0.25) <= parameters.arrival_radius_m);
}

TEST_CASE("a turn within beta is passed through without rotating") {
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  const double bend = 0.5 * parameters.heading_tolerance_rad;
  tracker.set_path(
      cells({{0.0, 0.0}, {0.2, 0.0}, {0.2 + 0.2 * std::cos(bend), 0.2 * std::sin(bend)}}));
  const Run run = drive(tracker, {0.0, 0.0, 0.0}, 3000);
  REQUIRE(run.commands.back().state == TrackingState::kGoalReached);
  for (const auto& c : run.commands)
    CHECK(c.state != TrackingState::kRotating);
}

TEST_CASE("translation is in robot coordinates: an omni base moves sideways when it must") {
  PathTracker tracker(TrackerParameters{});
  tracker.set_path(cells({{1.0, 0.0}, {2.0, 0.0}}));
  // Facing +z, the target lies to the robot's right (-z_R), 1 m away.
  const TrackerCommand c = tracker.update(0.0, 0.0, std::numbers::pi / 2);
  CHECK(c.state == TrackingState::kTranslating);
  CHECK(c.twist.vx_m_per_s == Approx(0.0).margin(1e-12));
  CHECK(c.twist.vz_m_per_s == Approx(-0.3));
  CHECK(c.twist.omega_rad_per_s == Approx(0.0).margin(1e-12));  // holds its heading
}

TEST_CASE("straying beyond the allowed deviation stops the robot and asks once for a new plan") {
  TrackerParameters parameters;
  parameters.max_deviation_m = 0.2;
  PathTracker tracker(parameters);
  tracker.set_path(cells({{0.0, 0.0}, {1.0, 0.0}, {2.0, 0.0}}));
  CHECK(tracker.update(0.0, 0.0, 0.0).state == TrackingState::kTranslating);  // O_0 reached
  CHECK(tracker.update(0.5, 0.1, 0.0).state == TrackingState::kTranslating);
  const TrackerCommand strayed = tracker.update(0.5, 0.3, 0.0);
  CHECK(strayed.state == TrackingState::kReplanRequested);
  CHECK(strayed.twist.vx_m_per_s == 0.0);
  CHECK(tracker.replan_requests() == 1);
  tracker.update(0.5, 0.3, 0.0);
  CHECK(tracker.replan_requests() == 1);  // one request until a new path comes
  tracker.set_path(cells({{0.55, 0.35}, {2.0, 0.0}}));
  CHECK(tracker.update(0.5, 0.3, 0.0).state == TrackingState::kTranslating);
}

namespace {
/// A straight run along +x from x = 0.05 m to 2.05 m through 0.1 m cell centres, starting at
/// the centre of the cell that holds `from_x_m`.
std::vector<Waypoint> run_along_x_from(double from_x_m) {
  std::vector<Waypoint> path;
  for (double x = std::floor(from_x_m / 0.1) * 0.1 + 0.05; x < 2.1; x += 0.1)
    path.push_back({x, 0.05, 0.0});
  return path;
}
}  // namespace

TEST_CASE("a new plan from the robot's own cell is joined at O_1 with no stop and no step back") {
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  tracker.set_path(run_along_x_from(0.05));
  // At kp1 for 1.45 s: x = 0.485 m, 3.5 cm past its cell's centre, more than r.
  Run before = drive(tracker, {0.05, 0.05, 0.0}, 145);
  const double past_centre = before.end.x - (std::floor(before.end.x / 0.1) * 0.1 + 0.05);
  REQUIRE(past_centre > parameters.arrival_radius_m);
  // The re-plan's O_0 is the centre of the robot's cell, here behind it. Joined at O_1, the
  // robot keeps going at kp1 along +x.
  const std::vector<Waypoint> replanned = run_along_x_from(before.end.x);
  tracker.set_path(replanned, before.end.x, before.end.z, before.end.theta);
  const Run after = drive(tracker, before.end, 100);
  for (const auto& c : after.commands) {
    CHECK(c.state == TrackingState::kTranslating);
    CHECK(c.twist.vx_m_per_s == Approx(parameters.speed_m_per_s));
  }
  // Without the robot's pose the path starts at O_0: a robot past it steps back to it first.
  PathTracker from_start(parameters);
  from_start.set_path(run_along_x_from(0.05));
  before = drive(from_start, {0.05, 0.05, 0.0}, 145);
  from_start.set_path(run_along_x_from(before.end.x));
  CHECK(from_start.update(before.end.x, before.end.z, 0.0).twist.vx_m_per_s < 0.0);
}

TEST_CASE(
    "a joined path that turns at O_0 is driven to O_1 with the robot's heading, then turned") {
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  // The robot, facing +x, 2 cm past the centre of its cell; the new path goes +z from there.
  tracker.set_path(cells({{0.35, 0.05}, {0.35, 0.15}, {0.35, 0.25}, {0.35, 0.35}}), 0.37, 0.05,
                   0.0);
  const TrackerCommand first = tracker.update(0.37, 0.05, 0.0);
  CHECK(first.state == TrackingState::kTranslating);
  CHECK(first.waypoint_index == 1);
  CHECK(first.twist.omega_rad_per_s == 0.0);
  // Toward O_1: sideways (+z in the world is +z in the robot frame at theta 0) and a little back.
  CHECK(first.twist.vz_m_per_s > 0.0);
  CHECK(first.twist.vx_m_per_s < 0.0);
  const Run run = drive(tracker, {0.37, 0.05, 0.0}, 3000);
  REQUIRE(run.commands.back().state == TrackingState::kGoalReached);
  CHECK(std::abs(omniflow::wrap_angle(run.end.theta - std::numbers::pi / 2)) <=
        parameters.heading_tolerance_rad);
  // The turn came at O_1, not before it.
  for (const auto& c : run.commands) {
    if (c.state != TrackingState::kRotating) continue;
    CHECK(c.waypoint_index == 1);
  }
}

TEST_CASE("a map that blocks the rest of the path is noticed, one behind the robot is not") {
  PathTracker tracker(TrackerParameters{});
  tracker.set_path(cells({{0.05, 0.05}, {0.15, 0.05}, {0.25, 0.05}, {0.35, 0.05}}));
  omniflow::OccupancyGrid grid = grid_of(4, {0, 0, 0, omniflow::OccupancyGrid::kBlocked});
  CHECK(tracker.remaining_path_blocked(grid, 0.05, 0.05));
  grid.cells = {omniflow::OccupancyGrid::kBlocked, 0, 0, 0};
  Base base{0.05, 0.05, 0.0};
  for (int k = 0; k < 100; ++k)
    base.apply(tracker.update(base.x, base.z, base.theta), 0.01);  // past O_0 and O_1
  CHECK_FALSE(tracker.remaining_path_blocked(grid, base.x, base.z));
  grid.cells = {0, 0, omniflow::OccupancyGrid::kUnknown, 0};
  CHECK_FALSE(tracker.remaining_path_blocked(grid, base.x, base.z));  // unknown: not known blocked
}

TEST_CASE("the blocked cell the robot stands in does not ask for a plan that starts there") {
  // The planner's way out of a start in an obstacle begins in the robot's own cell (a false
  // obstacle, or an estimate that drifted into one): asking again would bring it back.
  PathTracker tracker(TrackerParameters{});
  tracker.set_path(cells({{0.05, 0.05}, {0.15, 0.05}, {0.25, 0.05}, {0.35, 0.05}}));
  omniflow::OccupancyGrid grid = grid_of(4, {omniflow::OccupancyGrid::kBlocked, 0, 0, 0});
  CHECK_FALSE(tracker.remaining_path_blocked(grid, 0.04, 0.05));
  // Once the robot has left it, the same cell under a remaining waypoint counts again.
  CHECK(tracker.remaining_path_blocked(grid, 0.12, 0.05));
  grid.cells = {omniflow::OccupancyGrid::kBlocked, 0, omniflow::OccupancyGrid::kBlocked, 0};
  CHECK(tracker.remaining_path_blocked(grid, 0.04, 0.05));  // one further on still does
}

TEST_CASE("with a clearance, an obstacle beside the path blocks it, one against the robot not") {
  // A path along row 0 of a 10 x 4 grid of 0.1 m cells, from x = 0.05 to 0.95; an obstacle in
  // row 2 (its near edge 0.15 m from the path's line) at column 7.
  TrackerParameters parameters;
  parameters.path_clearance_m = 0.2;
  PathTracker tracker(parameters);
  std::vector<std::pair<double, double>> line;
  for (int c = 0; c < 10; ++c)
    line.push_back({0.05 + 0.1 * c, 0.05});
  tracker.set_path(cells(line));
  omniflow::OccupancyGrid grid = grid_of(10, std::vector<std::uint8_t>(40, 0));
  grid.cells[2 * 10 + 7] = omniflow::OccupancyGrid::kBlocked;
  CHECK(tracker.remaining_path_blocked(grid, 0.05, 0.05));
  // Out of reach: the same obstacle in row 3 is 0.25 m from the line.
  grid.cells[2 * 10 + 7] = 0;
  grid.cells[3 * 10 + 7] = omniflow::OccupancyGrid::kBlocked;
  CHECK_FALSE(tracker.remaining_path_blocked(grid, 0.05, 0.05));
  // Without a clearance, only a blocked cell under a waypoint counts.
  grid.cells[3 * 10 + 7] = 0;
  grid.cells[1 * 10 + 7] = omniflow::OccupancyGrid::kBlocked;
  CHECK_FALSE(PathTracker(TrackerParameters{}).remaining_path_blocked(grid, 0.05, 0.05));
  // An obstacle beside the robot, within its own clearance, is one it is already against: the
  // waypoints next to it do not ask again. One further along the path still does.
  grid.cells[1 * 10 + 7] = 0;
  grid.cells[1 * 10 + 1] = omniflow::OccupancyGrid::kBlocked;
  CHECK_FALSE(tracker.remaining_path_blocked(grid, 0.05, 0.05));
  grid.cells[1 * 10 + 8] = omniflow::OccupancyGrid::kBlocked;
  CHECK(tracker.remaining_path_blocked(grid, 0.05, 0.05));
}

TEST_CASE("without a path, or after a failed plan, the robot stands still") {
  PathTracker tracker(TrackerParameters{});
  CHECK(tracker.update(0, 0, 0).state == TrackingState::kIdle);
  CHECK(tracker.update(0, 0, 0).twist.vx_m_per_s == 0.0);
  tracker.set_no_path();
  CHECK(tracker.update(0, 0, 0).state == TrackingState::kNoPath);
}

TEST_CASE(
    "at full speed the robot brakes for a stop several cells ahead, within its deceleration") {
  // 3 m of 0.1 m cells along x, then a quarter turn: every cell before the corner is passed
  // through, so the stop is up to 30 waypoints ahead of the target while the robot brakes.
  // Under the node's slew limit, the braking the tracker asks for never exceeds what the limit
  // lets through, and the robot stops at the corner instead of running past it.
  const double period = 0.01, max_acceleration = 1.0;
  for (const double speed : {0.5, 0.8, 1.1547}) {
    TrackerParameters parameters;
    parameters.speed_m_per_s = speed;
    parameters.braking_deceleration_m_per_s2 = 0.4 * max_acceleration;
    PathTracker tracker(parameters);
    std::vector<std::pair<double, double>> centres;
    for (int i = 0; i <= 30; ++i)
      centres.push_back({0.05 + 0.1 * i, 0.05});
    for (int i = 1; i <= 5; ++i)
      centres.push_back({3.05, 0.05 + 0.1 * i});
    tracker.set_path(cells(centres));
    AccelerationLimit limit(max_acceleration, 4.0, period);
    Base base{0.05, 0.05, 0.0};
    double furthest_x = 0.0, fastest = 0.0;
    double largest_cut = 0.0;
    TrackerCommand command;
    for (int k = 0; k < 3000 && command.state != TrackingState::kGoalReached; ++k) {
      command = tracker.update(base.x, base.z, base.theta);
      const omniflow::BodyTwist applied = limit.limit(command.twist);
      const double wanted = std::hypot(command.twist.vx_m_per_s, command.twist.vz_m_per_s);
      const double got = std::hypot(applied.vx_m_per_s, applied.vz_m_per_s);
      // How much faster it wanted to slow down than the limit allowed (not counting the
      // arrival at the corner, where rotating in place asks for no translation at once).
      if (command.state == TrackingState::kTranslating) {
        largest_cut = std::max(largest_cut, got - wanted);
      }
      limit.commit(applied);
      command.twist = applied;
      base.apply(command, period);
      furthest_x = std::max(furthest_x, base.x);
      fastest = std::max(fastest, got);
    }
    INFO("speed " << speed);
    CHECK(command.state == TrackingState::kGoalReached);
    CHECK(fastest == Approx(speed).epsilon(1e-6));
    // Where accelerating meets the braking curve, a few steps are cut by a few mm/s; without
    // the look-ahead the cut at a stop would be the whole cruise speed at once.
    CHECK(largest_cut < 0.5 * max_acceleration * period);
    CHECK(furthest_x <= 3.05 + parameters.arrival_radius_m);
  }
}

TEST_CASE("braking looks no further along the path than its braking distance") {
  // A stop 2 m ahead does not slow a robot at 0.3 m/s (reach: max(0.3^2 / 0.8, 0.3 * 0.5) =
  // 0.15 m), however many pass-through cells lie before it.
  TrackerParameters parameters;
  PathTracker tracker(parameters);
  std::vector<std::pair<double, double>> centres;
  for (int i = 0; i <= 20; ++i)
    centres.push_back({0.1 * i, 0.0});
  centres.push_back({2.0, 1.0});
  tracker.set_path(cells(centres));
  tracker.update(0.0, 0.0, 0.0);
  CHECK(tracker.update(0.02, 0.0, 0.0).twist.vx_m_per_s == Approx(0.3));
  // 0.1 m before the corner: min(kp1, d / T, sqrt(2 a_b d)) = 0.1 / 0.5.
  for (int k = 0; k < 190; ++k)
    tracker.update(0.02 + 0.01 * k, 0.0, 0.0);
  CHECK(tracker.update(1.9, 0.0, 0.0).twist.vx_m_per_s == Approx(0.1 / 0.5));
  // 0.6 m before a stop at 1.1 m/s, constant braking binds: sqrt(2 a_b 0.6), a_b = 0.4.
  TrackerParameters fast;
  fast.speed_m_per_s = 1.1;
  PathTracker quick(fast);
  quick.set_path(cells(centres));
  quick.update(0.0, 0.0, 0.0);
  for (int k = 0; k < 140; ++k)
    quick.update(0.01 * k, 0.0, 0.0);
  CHECK(quick.update(1.4, 0.0, 0.0).twist.vx_m_per_s == Approx(std::sqrt(2 * 0.4 * 0.6)));
}

TEST_CASE("the acceleration limit holds in the world frame while the robot turns") {
  // A robot driving at 1 m/s while it turns at 10 rad/s: in 10 ms it turned by 0.1 rad, so
  // 1 m/s forward again is a world velocity turned by 0.1 rad, a change of 0.1 m/s, ten times
  // what 1 m/s^2 allows. The limit keeps the world velocity's change to 0.01 m/s.
  AccelerationLimit limit(1.0, 1000.0, 0.01);
  limit.commit({1.0, 0.0, 10.0});
  const omniflow::BodyTwist out = limit.limit({1.0, 0.0, 10.0});
  const auto world = omniflow::world_from_robot(0.1, {out.vx_m_per_s, out.vz_m_per_s});
  CHECK(std::hypot(world.x - 1.0, world.z) == Approx(0.01).epsilon(1e-9));
  // Over a whole turn of the ideal base, every step's world velocity change stays within it.
  Base base;
  TrackerCommand command;
  omniflow::PlanarVector previous{0.0, 0.0};
  double largest = 0.0;
  for (int k = 0; k < 300; ++k) {
    command.twist = limit.limit({1.0, 0.0, 1.5});
    limit.commit(command.twist);
    const auto now = omniflow::world_from_robot(
        base.theta, {command.twist.vx_m_per_s, command.twist.vz_m_per_s});
    if (k > 150) largest = std::max(largest, std::hypot(now.x - previous.x, now.z - previous.z));
    previous = now;
    base.apply(command, 0.01);
  }
  CHECK(largest <= 0.01 * (1.0 + 1e-6));
  CHECK(largest > 0.009);  // turning at 1.5 rad/s, it runs at the limit
  // Not turning, the limit caps a step up at 0.01 m/s and lets a steady speed through.
  AccelerationLimit straight(1.0, 4.0, 0.01);
  straight.commit({1.0, 0.0, 0.0});
  CHECK(straight.limit({1.0, 0.0, 0.0}).vx_m_per_s == Approx(1.0));
  CHECK(straight.limit({2.0, 0.0, 0.0}).vx_m_per_s == Approx(1.01));
  CHECK(straight.limit({1.0, 0.0, 1.0}).omega_rad_per_s == Approx(0.04));
}
