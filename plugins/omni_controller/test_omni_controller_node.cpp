// The omni_controller node in a graph with the planner: commands follow eq. 6 and are
// saturated together; the status names the path it tracks.
#include <cmath>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/omni_kinematics.hpp"
#include "omniflow/planar_geometry.hpp"

namespace {
// The geometry is given, not left to the defaults, so that the expectations below hold however
// config/robot.yaml's robot changes: r = 0.05 m, 20 rad/s (1.1547 m/s forward).
std::string graph(
    const std::string& controller_params,
    const std::string& geometry = "wheel_radius_m: 0.05, max_wheel_speed_rad_per_s: 20.0") {
  return R"(
scheduler: {base_rate_hz: 100, duration_s: 0.2}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 100, deadline_s: 0,
     params: {rows: "........../........../..........", resolution_m: 0.1}}
  - {name: here, plugin: pose_source, rate_hz: 100, deadline_s: 0,
     params: {x_m: 0.05, z_m: 0.15}}
  - {name: goal, plugin: pose_source, rate_hz: 100, deadline_s: 0,
     params: {x_m: 0.95, z_m: 0.15}}
  - {name: planner, plugin: planner, trigger: goal, deadline_s: 0}
  - {name: controller, plugin: omni_controller, rate_hz: 100, deadline_s: 0,
     params: {)" +
         geometry + ", " + controller_params + R"(}}
connections:
  - map.grid -> planner.grid
  - here.pose -> planner.pose
  - goal.pose -> planner.goal
  - planner.path -> controller.path
  - here.pose -> controller.pose
)";
}
}  // namespace

TEST_CASE("the controller turns its twist into eq. 6 wheel speeds and reports the path") {
  // Without the slew limit, so the first commands are the tracker's own.
  const auto outcome = omniflow::testing::run_graph(graph("max_acceleration_m_per_s2: 1000"));
  REQUIRE(outcome.error.empty());
  const auto& commands = outcome.wheel_commands.at("controller.command");
  const auto& status = outcome.tracking.at("controller.status");
  REQUIRE(commands.size() == 20);
  CHECK(status.back().state == omniflow::TrackingState::kTranslating);
  CHECK(status.back().path_sequence ==
        outcome.paths.at("planner.path").back().header.sequence_number);
  // The robot stands on O_0, its own cell centre, facing +x: it passes O_0 and heads for O_1
  // along +x at kp1 = 0.3 m/s.
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  const auto expected = kinematics.wheel_speeds({0.3, 0.0, 0.0});
  for (std::size_t i = 0; i < 3; ++i)
    CHECK(commands.back().wheel_rad_per_s[i] == Approx(expected[i]).margin(1e-9));
}

TEST_CASE("a command beyond the wheel limit is scaled down as a whole") {
  // kp1 at the forward limit (1.1547 m/s), on a path 1.9 m long (far enough not to brake yet),
  // with the robot 0.04 rad off the path's heading (within beta: it drives on) and a stiff
  // heading gain: the turn's share on top of the translation takes wheels 1 and 2 past 20 rad/s.
  const std::string row = "....................";
  const auto outcome = omniflow::testing::run_graph(
      graph("speed_m_per_s: 1.1547, heading_gain_per_s: 50, max_acceleration_m_per_s2: 1000, "
            "max_angular_acceleration_rad_per_s2: 1000"),
      {"map.rows=" + row + "/" + row + "/" + row, "goal.x_m=1.95", "here.theta_rad=-0.04"});
  REQUIRE(outcome.error.empty());
  const auto& command = outcome.wheel_commands.at("controller.command").back();
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  const auto along = omniflow::robot_from_world(-0.04, {1.1547, 0.0});
  const auto wanted = kinematics.wheel_speeds({along.x, along.z, 1.5});
  double largest_wanted = 0.0, largest = 0.0;
  for (std::size_t i = 0; i < 3; ++i) {
    largest_wanted = std::max(largest_wanted, std::abs(wanted[i]));
    largest = std::max(largest, std::abs(command.wheel_rad_per_s[i]));
  }
  REQUIRE(largest_wanted > 21.0);
  for (std::size_t i = 0; i < 3; ++i)
    CHECK(command.wheel_rad_per_s[i] / wanted[i] == Approx(20.0 / largest_wanted).epsilon(1e-6));
  CHECK(largest == Approx(20.0));
}

TEST_CASE("a speed beyond what the wheels can give forward is refused, with the limit") {
  const auto outcome = omniflow::testing::run_graph(graph("speed_m_per_s: 1.2"));
  CHECK_THAT(outcome.error, Catch::Contains("speed_m_per_s = 1.2 m/s is more than the wheels"));
  CHECK_THAT(outcome.error, Catch::Contains("at most 1.1547 m/s forward"));
  // The limit follows the wheels: twice their top speed, twice the limit.
  CHECK(omniflow::testing::run_graph(
            graph("speed_m_per_s: 2.3", "wheel_radius_m: 0.05, max_wheel_speed_rad_per_s: 40.0"))
            .error.empty());
}

TEST_CASE("the commanded speed ramps up at the acceleration limit") {
  const auto outcome = omniflow::testing::run_graph(graph("max_acceleration_m_per_s2: 0.5"));
  REQUIRE(outcome.error.empty());
  // A message per 10 ms tick; the speed grows by 0.5 m/s^2 * 10 ms = 5 mm/s per tick.
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  const auto& commands = outcome.wheel_commands.at("controller.command");
  REQUIRE(commands.size() == 20);
  for (std::size_t k = 0; k < commands.size(); ++k) {
    const double speed = kinematics.twist(commands[k].wheel_rad_per_s).vx_m_per_s;
    CHECK(speed == Approx(0.005 * static_cast<double>(k + 1)).margin(1e-9));
  }
}
