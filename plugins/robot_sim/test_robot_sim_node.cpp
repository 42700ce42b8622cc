// The robot_sim node in a graph: rates of its streams, stamps, a standing robot, a collision.
#include <cmath>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

TEST_CASE("the simulator publishes truth and encoders every tick and the pose sensor at 60 Hz") {
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 1}
nodes:
  - {name: sim, plugin: robot_sim, rate_hz: 1000, deadline_s: 0,
     params: {start_x_m: 1.0, start_z_m: 2.0, start_theta_rad: 0.5}}
)");
  REQUIRE(outcome.error.empty());
  const auto& truth = outcome.poses.at("sim.true_pose");
  CHECK(truth.size() == 1000);
  CHECK(outcome.wheel_speeds.at("sim.wheel_speeds").size() == 1000);
  const auto& sensor = outcome.poses.at("sim.pose_sensor");
  CHECK(sensor.size() == 60);
  // Samples fall at the first tick at or after k / 60 s.
  for (std::size_t k = 0; k < sensor.size(); ++k) {
    const auto expected_ms = static_cast<std::int64_t>(std::ceil(k * 1000.0 / 60.0 - 1e-9));
    CHECK(sensor[k].header.stamp_ns == expected_ms * 1'000'000);
    CHECK(sensor[k].header.sequence_number == k);
  }
  // No command: the robot stands still, and the sensor scatters around it by about 1 cm.
  CHECK(truth.back().x_m == 1.0);
  CHECK(truth.back().theta_rad == 0.5);
  double worst = 0.0;
  for (const auto& s : sensor)
    worst = std::max(worst, std::hypot(s.x_m - 1.0, s.z_m - 2.0));
  CHECK(worst > 0.001);
  CHECK(worst < 0.06);
  CHECK(outcome.scalars.count("sim.collisions") == 0);
}

TEST_CASE("a robot placed against a wall reports one collision") {
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.1}
nodes:
  - {name: map, plugin: grid_source, rate_hz: 10, deadline_s: 0,
     params: {rows: "...../...#./.....", resolution_m: 0.1}}
  - {name: sim, plugin: robot_sim, rate_hz: 1000, deadline_s: 0,
     params: {start_x_m: 0.25, start_z_m: 0.15, footprint_radius_m: 0.1}}
connections:
  - map.grid -> sim.grid
)");
  REQUIRE(outcome.error.empty());
  const auto& collisions = outcome.scalars.at("sim.collisions");
  REQUIRE(collisions.size() == 1);
  CHECK(collisions[0].value == 1.0);
}
