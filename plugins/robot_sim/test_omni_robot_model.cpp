// The simulator's models: motor lag, exact straight-line motion without slip, encoder
// quantisation, slip statistics, pose sensor noise and the footprint collision test.
#include <cmath>
#include <numbers>

#include <catch2/catch.hpp>

#include "omni_robot_model.hpp"
#include "omniflow/planar_geometry.hpp"

namespace simulation = omniflow::simulation;

namespace {
constexpr double kDt = 0.001;
simulation::RobotModelParameters no_slip() {
  simulation::RobotModelParameters p;
  p.slip_stddev = 0.0;
  return p;
}
}  // namespace

TEST_CASE("each motor approaches its command with the configured time constant") {
  simulation::OmniRobotModel model(no_slip(), {}, 1);
  const omniflow::WheelVector command{10.0, -5.0, 2.0};
  for (int k = 0; k < 30; ++k)  // tau = 30 ms
    model.step(command, kDt);
  for (std::size_t i = 0; i < 3; ++i)
    CHECK(model.wheel_speeds()[i] == Approx(command[i] * (1.0 - std::exp(-1.0))).epsilon(1e-9));
}

TEST_CASE("without slip the robot drives exactly the commanded twist, along its heading") {
  const double heading = 0.7;
  simulation::OmniRobotModel model(no_slip(), {1.0, 2.0, heading}, 1);
  const omniflow::WheelVector command = model.kinematics().wheel_speeds({0.3, 0.0, 0.0});
  const double seconds = 2.0;
  for (int k = 0; k < 2000; ++k)
    model.step(command, kDt);
  // Distance under a first-order lag: v (T - tau (1 - exp(-T / tau))).
  const double tau = 0.03;
  const double distance = 0.3 * (seconds - tau * (1.0 - std::exp(-seconds / tau)));
  CHECK(model.pose().x_m == Approx(1.0 + distance * std::cos(heading)).epsilon(1e-9));
  CHECK(model.pose().z_m == Approx(2.0 + distance * std::sin(heading)).epsilon(1e-9));
  CHECK(model.pose().theta_rad == Approx(heading).margin(1e-12));
  CHECK(model.twist().vx_m_per_s == Approx(0.3).epsilon(1e-9));
}

TEST_CASE("encoders report whole counts per step, and their sum is the true rotation") {
  auto parameters = no_slip();
  parameters.encoder_counts_per_rev = 4096;
  simulation::OmniRobotModel model(parameters, {}, 1);
  const double count_speed = 2.0 * std::numbers::pi / 4096.0 / kDt;  // one count per step
  double sum = 0.0;
  for (int k = 0; k < 1000; ++k) {
    model.step({5.0, 5.0, 5.0}, kDt);
    const double counts = model.encoder_speeds()[0] / count_speed;
    REQUIRE(std::abs(counts - std::round(counts)) < 1e-6);
    sum += model.encoder_speeds()[0] * kDt;
  }
  const double true_angle = 5.0 * (1.0 - 0.03 * (1.0 - std::exp(-1.0 / 0.03)));
  CHECK(std::abs(sum - true_angle) <= 2.0 * std::numbers::pi / 4096.0);
}

TEST_CASE("slip makes the ground differ from the encoders by the configured amount") {
  simulation::RobotModelParameters parameters;  // 2 % slip, 0.5 s correlation
  simulation::OmniRobotModel slipping(parameters, {}, 7);
  simulation::OmniRobotModel ideal(no_slip(), {}, 7);
  const omniflow::WheelVector command = ideal.kinematics().wheel_speeds({0.0, 0.0, 1.0});
  double sum_squares = 0.0;
  int samples = 0;
  for (int k = 0; k < 200'000; ++k) {
    slipping.step(command, kDt);
    ideal.step(command, kDt);
    if (k > 1000) {
      const double relative = slipping.twist().omega_rad_per_s / ideal.twist().omega_rad_per_s - 1;
      sum_squares += relative * relative;
      ++samples;
    }
  }
  // omega is the mean of three independent slips: std 2 % / sqrt(3).
  const double measured = std::sqrt(sum_squares / samples);
  CHECK(measured == Approx(0.02 / std::sqrt(3.0)).epsilon(0.2));
  // The encoders see the wheels, not the ground.
  CHECK(slipping.encoder_speeds()[0] == Approx(ideal.encoder_speeds()[0]).margin(1e-9));
}

TEST_CASE("the pose sensor's noise and drift have the configured sizes") {
  simulation::PoseSensorParameters parameters;
  parameters.drift_m = 0.0;
  parameters.drift_rad = 0.0;
  simulation::PoseSensorModel white(parameters, 3);
  double sum_x = 0.0, sum_xx = 0.0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const double x = white.measure({1.0, 2.0, 3.1}).x_m - 1.0;
    sum_x += x;
    sum_xx += x * x;
  }
  CHECK(std::abs(sum_x / n) < 3.0 * 0.01 / std::sqrt(n));
  CHECK(std::sqrt(sum_xx / n) == Approx(0.01).epsilon(0.05));

  simulation::PoseSensorParameters drifting;
  drifting.noise_m = 0.0;
  drifting.noise_rad = 0.0;
  drifting.drift_correlation_time_s = 1.0;
  simulation::PoseSensorModel sensor(drifting, 5);
  double drift_squares = 0.0;
  int samples = 0;
  for (int k = 0; k < 400'000; ++k) {
    sensor.advance(kDt);
    if (k % 100 == 0) {
      const double bias = sensor.measure({}).x_m;
      drift_squares += bias * bias;
      ++samples;
    }
  }
  CHECK(std::sqrt(drift_squares / samples) == Approx(0.005).epsilon(0.15));
  CHECK(std::abs(omniflow::wrap_angle(sensor.measure({0, 0, 3.14159}).theta_rad)) <=
        std::numbers::pi);
}

TEST_CASE("the footprint collides with blocked cells it overlaps and with the map edge") {
  // 5 x 5 cells of 0.1 m, the centre cell (2, 2) blocked.
  std::vector<bool> blocked(25, false);
  blocked[2 * 5 + 2] = true;
  const simulation::CollisionMap map(5, 5, 0.1, 0.0, 0.0, blocked);
  CHECK(map.collides(0.25, 0.25, 0.01));         // inside the blocked cell
  CHECK(map.collides(0.15, 0.25, 0.051));        // reaches x = 0.201
  CHECK_FALSE(map.collides(0.15, 0.25, 0.049));  // stops at x = 0.199
  CHECK_FALSE(map.collides(0.15, 0.15, 0.07));   // corner (0.2, 0.2) is 0.0707 away
  CHECK(map.collides(0.15, 0.15, 0.072));
  CHECK(map.collides(0.02, 0.45, 0.03));                            // past the left edge
  CHECK_FALSE(simulation::CollisionMap().collides(0.0, 0.0, 1.0));  // no map, no walls
}
