// The omni_controller node in a graph with the planner: commands follow eq. 6 and are
// saturated together; the status names the path it tracks.
#include <cmath>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/omni_kinematics.hpp"

namespace {
std::string graph(const std::string& controller_params) {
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
         controller_params + R"(}}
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
  const auto outcome =
      omniflow::testing::run_graph(graph("speed_m_per_s: 5.0, max_acceleration_m_per_s2: 1000"));
  REQUIRE(outcome.error.empty());
  const auto& command = outcome.wheel_commands.at("controller.command").back();
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  const auto wanted = kinematics.wheel_speeds({5.0, 0.0, 0.0});
  double largest = 0.0;
  for (std::size_t i = 0; i < 3; ++i) {
    largest = std::max(largest, std::abs(command.wheel_rad_per_s[i]));
    if (std::abs(wanted[i]) > 1e-9) {  // wheel 2, at 180 degrees, does not turn for +x
      CHECK(command.wheel_rad_per_s[i] / wanted[i] == Approx(20.0 / 86.60254037844386));
    }
  }
  CHECK(largest == Approx(20.0));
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
