// The node's slew limit on the commanded motion, in the world frame.
#pragma once

#include <algorithm>
#include <cmath>

#include "omniflow/omni_kinematics.hpp"
#include "omniflow/planar_geometry.hpp"

namespace omniflow::control {

/// Bounds the change of the commanded velocity between two control steps as the world sees it:
///
///     |v_k - Rot(-omega_k-1 dt) v_k-1| <= a_max dt,     |omega_k - omega_k-1| <= alpha_max dt,
///
/// all in the robot frame. A robot that turned by omega dt since the last step sees an
/// unchanged world velocity rotated by -omega dt. A limit on the robot-frame velocity alone
/// would let a robot that turns while it drives accelerate by |omega| |v| in the world
/// (1.5 m/s^2 at 1 m/s and 1.5 rad/s) however small the limit: a constant v_R is a velocity
/// that turns with the robot. The turn is the commanded one, not the estimate's: a correction
/// of the estimated heading (a VO pose fused) is no motion of the robot, and must not steer it.
class AccelerationLimit final {
 public:
  AccelerationLimit(double max_acceleration_m_per_s2, double max_angular_acceleration_rad_per_s2,
                    double period_s)
      : period_s_(period_s),
        max_speed_step_(max_acceleration_m_per_s2 * period_s),
        max_rate_step_(max_angular_acceleration_rad_per_s2 * period_s) {}

  /// The nearest twist to `wanted` (robot frame) within the limits of the last committed one.
  BodyTwist limit(const BodyTwist& wanted) const {
    // The last velocity, unchanged in the world, in the robot frame of now.
    const PlanarVector before = robot_from_world(previous_.omega_rad_per_s * period_s_,
                                                 {previous_.vx_m_per_s, previous_.vz_m_per_s});
    BodyTwist out = wanted;
    const double dx = wanted.vx_m_per_s - before.x, dz = wanted.vz_m_per_s - before.z;
    const double step = std::hypot(dx, dz);
    if (step > max_speed_step_) {
      out.vx_m_per_s = before.x + dx * max_speed_step_ / step;
      out.vz_m_per_s = before.z + dz * max_speed_step_ / step;
    }
    out.omega_rad_per_s =
        std::clamp(wanted.omega_rad_per_s, previous_.omega_rad_per_s - max_rate_step_,
                   previous_.omega_rad_per_s + max_rate_step_);
    return out;
  }

  /// What the base was finally commanded (after the wheels' saturation).
  void commit(const BodyTwist& applied) { previous_ = applied; }

 private:
  double period_s_;
  double max_speed_step_;
  double max_rate_step_;
  BodyTwist previous_;
};

}  // namespace omniflow::control
