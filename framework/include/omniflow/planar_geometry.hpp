// Ground-plane geometry shared by the navigation plugins.
//
// Frames (see messages.hpp): the world frame's ground plane is (x, z); a heading theta is
// measured from the world +x axis toward +z. The robot frame has x_R along the heading
// (forward) and z_R at theta + pi/2, so a robot-frame vector v_R is v_W = Rot(theta) * v_R
// in the world frame.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>

namespace omniflow {

/// A planar vector (x, z), in metres or metres per second as the name using it says.
struct PlanarVector {
  double x = 0.0;
  double z = 0.0;
};

/// The angle equal to `angle` modulo 2 pi, in [-pi, pi). Exact at multiples of 2 pi.
inline double wrap_angle(double angle) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  double wrapped = std::fmod(angle + std::numbers::pi, kTwoPi);
  if (wrapped < 0.0) wrapped += kTwoPi;
  return wrapped - std::numbers::pi;
}

/// v_W = Rot(theta) v_R.
inline PlanarVector world_from_robot(double theta_rad, PlanarVector robot) {
  const double c = std::cos(theta_rad);
  const double s = std::sin(theta_rad);
  return {c * robot.x - s * robot.z, s * robot.x + c * robot.z};
}

/// v_R = Rot(theta)^T v_W.
inline PlanarVector robot_from_world(double theta_rad, PlanarVector world) {
  const double c = std::cos(theta_rad);
  const double s = std::sin(theta_rad);
  return {c * world.x + s * world.z, -s * world.x + c * world.z};
}

/// The point of segment [a, b] nearest to p: a + t (b - a) with t = clamp(((p - a).(b - a)) /
/// |b - a|^2, 0, 1); a itself for a degenerate segment.
inline PlanarVector closest_point_on_segment(PlanarVector a, PlanarVector b, PlanarVector p) {
  const double dx = b.x - a.x, dz = b.z - a.z;
  const double length_squared = dx * dx + dz * dz;
  const double t =
      length_squared > 0.0
          ? std::clamp(((p.x - a.x) * dx + (p.z - a.z) * dz) / length_squared, 0.0, 1.0)
          : 0.0;
  return {a.x + t * dx, a.z + t * dz};
}

}  // namespace omniflow
