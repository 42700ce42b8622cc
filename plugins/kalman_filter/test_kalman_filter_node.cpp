// The kalman_filter node in a graph. Fusion with moving wheels is tested end to end with the
// simulator in tests/test_warehouse_sim.cpp; here: start-up, steady state and configuration.
#include <cmath>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

TEST_CASE("the node starts at the first visual pose and settles on a standing robot") {
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.5}
nodes:
  - {name: camera, plugin: pose_source, rate_hz: 50, deadline_s: 0,
     params: {x_m: 1.5, z_m: -0.5, theta_rad: 1.5707963267948966}}
  - {name: filter, plugin: kalman_filter, rate_hz: 1000, deadline_s: 0}
connections:
  - camera.pose -> filter.pose
)");
  REQUIRE(outcome.error.empty());
  const auto& estimates = outcome.poses.at("filter.estimate");
  REQUIRE(!estimates.empty());
  CHECK(estimates.front().header.stamp_ns == 0);  // camera and filter both release at 0
  CHECK(estimates.back().x_m == Approx(1.5).margin(1e-9));
  CHECK(estimates.back().z_m == Approx(-0.5).margin(1e-9));
  CHECK(estimates.back().theta_rad == Approx(1.5707963267948966).margin(1e-9));
  const auto& states = outcome.filter_states.at("filter.state");
  REQUIRE(states.size() == estimates.size());
  // The position variance shrinks below the single-measurement 1e-4 as poses accumulate.
  CHECK(states.back().covariance[0] < 1e-4);
  CHECK(states.back().covariance[0] > 0.0);
}

TEST_CASE("the filter refuses to run without a rate") {
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.01}
nodes:
  - {name: camera, plugin: pose_source, rate_hz: 50, deadline_s: 0}
  - {name: filter, plugin: kalman_filter, trigger: pose, deadline_s: 0}
connections:
  - camera.pose -> filter.pose
)");
  CHECK_THAT(outcome.error, Catch::Contains("give it rate_hz"));
}

TEST_CASE("a filter whose poses keep failing the gate restarts from the camera") {
  // The camera's pose jumps 2 m at 0.2 s (a kidnapped robot): every later pose fails the NIS
  // gate until 30 in a row have, then the filter starts again from the next one.
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 1.2}
nodes:
  - {name: camera, plugin: pose_source, rate_hz: 50, deadline_s: 0,
     params: {x_m: 0.0, jump_at_s: 0.2, jump_x_m: 2.0}}
  - {name: filter, plugin: kalman_filter, rate_hz: 1000, deadline_s: 0}
connections:
  - camera.pose -> filter.pose
)");
  REQUIRE(outcome.error.empty());
  const auto& estimates = outcome.poses.at("filter.estimate");
  auto x_at = [&](double seconds) {
    for (const auto& e : estimates) {
      if (e.header.stamp_ns >= static_cast<std::int64_t>(seconds * 1e9)) return e.x_m;
    }
    return std::nan("");
  };
  CHECK(x_at(0.5) == Approx(0.0).margin(1e-6));  // still rejecting
  CHECK(x_at(1.1) == Approx(2.0).margin(1e-6));  // restarted at 0.2 + 30 * 0.02 = 0.8 s
}

TEST_CASE("a pose stamped in the past is fused at its stamp, not as if it were current") {
  // The robot turns at 1 rad/s and each visual pose arrives 20 ms after the image it describes
  // (a camera frame plus VO's deadline). Fused as current, the estimate would lag by 0.02 rad.
  auto final_error = [](const std::string& delay_s, const std::string& max_delay_s) {
    const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 3.0}
nodes:
  - {name: camera, plugin: pose_source, rate_hz: 50, deadline_s: 0,
     params: {omega_rad_per_s: 1.0, stamp_delay_s: )" +
                                                      delay_s + R"(}}
  - {name: filter, plugin: kalman_filter, rate_hz: 1000, deadline_s: 0,
     params: {max_pose_delay_s: )" + max_delay_s + R"(, k3: 0.01}}
connections:
  - camera.pose -> filter.pose
)");
    REQUIRE(outcome.error.empty());
    const auto& estimates = outcome.poses.at("filter.estimate");
    REQUIRE(!estimates.empty());
    const auto& last = estimates.back();
    return last.theta_rad - 1.0 * static_cast<double>(last.header.stamp_ns) * 1e-9;
  };
  CHECK(std::abs(final_error("0.02", "0.1")) < 0.004);
  // With no history to roll back into, a late pose is dropped: the estimate coasts on its own
  // prediction and cannot track the turn as well.
  CHECK(std::abs(final_error("0.02", "0.0")) > 0.01);
}

TEST_CASE("a filter told its start publishes from the first tick, before any visual pose") {
  const auto outcome = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.2}
nodes:
  - {name: camera, plugin: pose_source, rate_hz: 50, deadline_s: 0,
     params: {x_m: 2.0, z_m: 1.5, stamp_delay_s: 0.1}}
  - {name: filter, plugin: kalman_filter, rate_hz: 1000, deadline_s: 0,
     params: {start_at_initial_pose: true, initial_x_m: 2.0, initial_z_m: 1.5}}
connections:
  - camera.pose -> filter.pose
)");
  REQUIRE(outcome.error.empty());
  const auto& estimates = outcome.poses.at("filter.estimate");
  REQUIRE(!estimates.empty());
  CHECK(estimates.front().header.stamp_ns == 0);
  CHECK(estimates.front().x_m == Approx(2.0));
  CHECK(estimates.back().x_m == Approx(2.0).margin(1e-6));
}
