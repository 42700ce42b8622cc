// Eq. 6 and its inverse, saturation, and the planar helpers the navigation plugins share.
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include <catch2/catch.hpp>

#include "omniflow/omni_kinematics.hpp"
#include "omniflow/planar_geometry.hpp"

using omniflow::BodyTwist;
using omniflow::OmniKinematics;

TEST_CASE("eq. 6: each wheel's speed is its tangential contact velocity over r") {
  const OmniKinematics kinematics(0.03, 0.20);  // the default numbering, the paper's
  // Pure rotation: every wheel turns at L omega / r.
  for (double w : kinematics.wheel_speeds({0.0, 0.0, 1.0}))
    CHECK(w == Approx(0.20 / 0.03));
  // Forward at 1 m/s with wheels at -60, 60 and 180 degrees: -sin(alpha_i) / r.
  const auto forward = kinematics.wheel_speeds({1.0, 0.0, 0.0});
  CHECK(forward[0] == Approx(std::sin(std::numbers::pi / 3) / 0.03));
  CHECK(forward[1] == Approx(-std::sin(std::numbers::pi / 3) / 0.03));
  CHECK(forward[2] == Approx(0.0).margin(1e-12));
  // Sideways: cos(alpha_i) / r.
  const auto left = kinematics.wheel_speeds({0.0, 1.0, 0.0});
  CHECK(left[0] == Approx(0.5 / 0.03));
  CHECK(left[1] == Approx(0.5 / 0.03));
  CHECK(left[2] == Approx(-1.0 / 0.03));
}

TEST_CASE("eq. 6 is the paper's matrix, in the paper's axes, with its wheels renumbered") {
  // The paper: |V_i| = M (V_x, V_z, omega_r) in its camera's axes, x to the right and z
  // forward (the optical axis), V_i the rim speed r phi'_i. In ours (x_R forward, z_R left)
  // its V_z is v_x and its V_x is -v_z. The default alpha_1 = -pi/3 numbers the wheels as the
  // paper does; the earlier pi/3 (60, 180, 300 degrees) made ours 1, 2, 3 its 2, 3, 1
  // (plugins/omni_controller/README.md, "Eq. 6 against the paper's letter").
  const double h = std::sqrt(3.0) / 2.0, L = 0.20, r = 0.03;
  const double paper[3][3] = {{-0.5, h, L}, {-0.5, -h, L}, {1.0, 0.0, L}};
  const int earlier_of_paper[3] = {2, 0, 1};  // the paper's wheel 1 was our wheel 3, and so on
  const OmniKinematics shipped(r, L);
  const OmniKinematics earlier_numbering(r, L, std::numbers::pi / 3);
  for (const auto [right, forward, omega] :
       {std::array{0.3, 0.0, 0.0}, {0.0, 0.7, 0.0}, {0.0, 0.0, 1.1}, {-0.4, 0.25, -0.6}}) {
    const auto wheels = shipped.wheel_speeds({forward, -right, omega});
    const auto earlier = earlier_numbering.wheel_speeds({forward, -right, omega});
    for (int i = 0; i < 3; ++i) {
      INFO("the paper's wheel " << i + 1 << ", (V_x, V_z, omega) = (" << right << ", " << forward
                                << ", " << omega << ")");
      const double expected = paper[i][0] * right + paper[i][1] * forward + paper[i][2] * omega;
      CHECK(r * wheels[i] == Approx(expected).margin(1e-12));
      CHECK(r * earlier[earlier_of_paper[i]] == Approx(expected).margin(1e-12));
    }
  }
}

TEST_CASE("the wheels' speed limit bounds a translation between r phi' and r phi' / cos 30 deg") {
  const OmniKinematics kinematics(0.05, 0.20);
  // Forward lies between wheels 1 and 2; wheel 3's rolling direction is sideways.
  CHECK(kinematics.max_translation_speed(0.0, 20.0) ==
        Approx(0.05 * 20.0 / std::cos(std::numbers::pi / 6)));
  CHECK(kinematics.max_translation_speed(std::numbers::pi / 2, 20.0) == Approx(0.05 * 20.0));
  // At that speed the busiest wheel is at its limit, in any direction.
  for (double psi = -3.0; psi < 3.2; psi += 0.37) {
    const double v = kinematics.max_translation_speed(psi, 20.0);
    const auto wheels = kinematics.wheel_speeds({v * std::cos(psi), v * std::sin(psi), 0.0});
    CHECK(std::max({std::abs(wheels[0]), std::abs(wheels[1]), std::abs(wheels[2])}) ==
          Approx(20.0));
  }
}

TEST_CASE("the inverse of eq. 6 recovers any twist, for any mounting angle") {
  for (double alpha : {0.0, std::numbers::pi / 3, 1.0, -2.5}) {
    const OmniKinematics kinematics(0.04, 0.17, alpha);
    for (const BodyTwist twist : {BodyTwist{0.3, -0.1, 0.5}, BodyTwist{-1.0, 2.0, -3.0}}) {
      const BodyTwist back = kinematics.twist(kinematics.wheel_speeds(twist));
      CHECK(back.vx_m_per_s == Approx(twist.vx_m_per_s).margin(1e-12));
      CHECK(back.vz_m_per_s == Approx(twist.vz_m_per_s).margin(1e-12));
      CHECK(back.omega_rad_per_s == Approx(twist.omega_rad_per_s).margin(1e-12));
    }
  }
  // The closed form for 120 degrees: omega = r / (3 L) sum(phi').
  const OmniKinematics kinematics(0.05, 0.20);
  CHECK(kinematics.twist({1.0, 2.0, 3.0}).omega_rad_per_s == Approx(0.05 / 0.6 * 6.0));
}

TEST_CASE("saturation scales all three wheels together, keeping the direction of motion") {
  const OmniKinematics kinematics(0.05, 0.20);
  const BodyTwist wanted{2.0, 1.0, 0.5};
  auto wheels = kinematics.wheel_speeds(wanted);
  const double scale = OmniKinematics::saturate(wheels, 20.0);
  CHECK(scale < 1.0);
  CHECK(std::max({std::abs(wheels[0]), std::abs(wheels[1]), std::abs(wheels[2])}) == Approx(20.0));
  const BodyTwist got = kinematics.twist(wheels);
  CHECK(got.vx_m_per_s / got.vz_m_per_s == Approx(2.0));
  CHECK(got.omega_rad_per_s / got.vx_m_per_s == Approx(0.25));
  auto slow = kinematics.wheel_speeds({0.1, 0.0, 0.0});
  const auto before = slow;
  CHECK(OmniKinematics::saturate(slow, 20.0) == 1.0);
  CHECK(slow == before);
}

TEST_CASE("bad geometry is refused") {
  CHECK_THROWS_WITH(OmniKinematics(0.0, 0.2), Catch::Contains("must be positive"));
  CHECK_THROWS_WITH(OmniKinematics(0.05, -1.0), Catch::Contains("must be positive"));
}

TEST_CASE("angles wrap to the half-open interval from -pi to pi, and frames rotate both ways") {
  CHECK(omniflow::wrap_angle(std::numbers::pi) == Approx(-std::numbers::pi));
  CHECK(omniflow::wrap_angle(-std::numbers::pi) == Approx(-std::numbers::pi));
  CHECK(omniflow::wrap_angle(3 * std::numbers::pi / 2) == Approx(-std::numbers::pi / 2));
  CHECK(omniflow::wrap_angle(-7.0) == Approx(-7.0 + 2 * std::numbers::pi));
  CHECK(omniflow::wrap_angle(0.25) == 0.25);
  const auto world = omniflow::world_from_robot(std::numbers::pi / 2, {1.0, 0.0});
  CHECK(world.x == Approx(0.0).margin(1e-15));
  CHECK(world.z == Approx(1.0));
  const auto back = omniflow::robot_from_world(0.3, omniflow::world_from_robot(0.3, {0.2, -0.7}));
  CHECK(back.x == Approx(0.2));
  CHECK(back.z == Approx(-0.7));
}

TEST_CASE("the closest point of a segment is its foot, an end, or the start of a degenerate one") {
  using omniflow::closest_point_on_segment;
  const auto foot = closest_point_on_segment({0, 0}, {2, 0}, {0.5, 1.0});
  CHECK(foot.x == 0.5);
  CHECK(foot.z == 0.0);
  const auto end = closest_point_on_segment({0, 0}, {2, 0}, {3.0, -1.0});
  CHECK(end.x == 2.0);
  const auto start = closest_point_on_segment({0, 0}, {2, 0}, {-1.0, 0.5});
  CHECK(start.x == 0.0);
  const auto point = closest_point_on_segment({1, 1}, {1, 1}, {5.0, 5.0});
  CHECK(point.x == 1.0);
  CHECK(point.z == 1.0);
}
