// Kinematics of the three-wheeled omni-directional robot (TOMR), eq. 6.
//
// Shared by the controller (body velocity -> wheel commands), the Kalman filter (encoder wheel
// speeds -> body velocity) and the simulator, so all three use one model of one robot.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace omniflow {

/// Body velocity in the robot frame: forward, leftward (m/s) and yaw rate (rad/s).
struct BodyTwist {
  double vx_m_per_s = 0.0;
  double vz_m_per_s = 0.0;
  double omega_rad_per_s = 0.0;
};

using WheelVector = std::array<double, 3>;

/// Eq. 6 for three omni-wheels of radius r, at distance L from the centre, mounted at angles
/// alpha_i = alpha_1 + (i - 1) * 2 pi / 3 from the robot's x_R axis, each rolling along the
/// tangent (-sin alpha_i, cos alpha_i):
///
///     phi'_i = ( -sin(alpha_i) v_x + cos(alpha_i) v_z + L omega ) / r,     i = 1, 2, 3     (6)
///
/// i.e. phi' = J [v_x, v_z, omega]^T. The inverse J^-1 (forward kinematics, wheels to body)
/// exists for any three distinct angles; for the 120-degree layout it is
/// v_x = -(2r/3) sum sin(alpha_i) phi'_i, v_z = (2r/3) sum cos(alpha_i) phi'_i,
/// omega = r/(3L) sum phi'_i. The default alpha_1 = -pi/3 numbers the wheels as the paper's
/// eq. 6 (-60, 60, 180 degrees) and leaves the front (x_R) between wheels 1 and 2, where the
/// camera looks out.
class OmniKinematics final {
 public:
  static constexpr double kDefaultFirstWheelAngleRad = -std::numbers::pi / 3.0;

  OmniKinematics(double wheel_radius_m, double center_to_wheel_m,
                 double first_wheel_angle_rad = kDefaultFirstWheelAngleRad)
      : wheel_radius_m_(wheel_radius_m), center_to_wheel_m_(center_to_wheel_m) {
    if (!(wheel_radius_m > 0.0) || !(center_to_wheel_m > 0.0)) {
      throw std::invalid_argument("omni kinematics: wheel radius and L must be positive");
    }
    for (int i = 0; i < 3; ++i) {
      const double alpha = first_wheel_angle_rad + i * 2.0 * std::numbers::pi / 3.0;
      jacobian_[i] = {-std::sin(alpha) / wheel_radius_m, std::cos(alpha) / wheel_radius_m,
                      center_to_wheel_m / wheel_radius_m};
    }
    inverse_ = invert(jacobian_);
  }

  /// Eq. 6: wheel angular velocities (rad/s) that produce `twist`.
  WheelVector wheel_speeds(const BodyTwist& twist) const {
    WheelVector wheels{};
    for (int i = 0; i < 3; ++i) {
      wheels[i] = jacobian_[i][0] * twist.vx_m_per_s + jacobian_[i][1] * twist.vz_m_per_s +
                  jacobian_[i][2] * twist.omega_rad_per_s;
    }
    return wheels;
  }

  /// Inverse of eq. 6: the body twist that wheel speeds (rad/s) produce without slip.
  BodyTwist twist(const WheelVector& wheels) const {
    std::array<double, 3> body{};
    for (int row = 0; row < 3; ++row) {
      body[row] = inverse_[row][0] * wheels[0] + inverse_[row][1] * wheels[1] +
                  inverse_[row][2] * wheels[2];
    }
    return {body[0], body[1], body[2]};
  }

  /// Row `row` of J^-1: how each wheel speed contributes to v_x, v_z or omega. The filter uses
  /// it to carry encoder noise into body-velocity covariance.
  const std::array<double, 3>& inverse_row(int row) const { return inverse_[row]; }

  /// Scales all three wheels by one factor so none exceeds `max_rad_per_s`: the direction of
  /// motion and the ratio of turning to translating are kept. Returns the factor (<= 1).
  static double saturate(WheelVector& wheels, double max_rad_per_s) {
    const double largest =
        std::max({std::abs(wheels[0]), std::abs(wheels[1]), std::abs(wheels[2])});
    if (largest <= max_rad_per_s) return 1.0;
    const double scale = max_rad_per_s / largest;
    for (double& w : wheels)
      w *= scale;
    return scale;
  }

  /// The fastest pure translation (no turn) in the direction `direction_rad` of the robot frame
  /// (0: x_R, forward) with no wheel above `max_rad_per_s`: by eq. 6 the wheels turn at
  /// v |-sin(alpha_i) cos(psi) + cos(alpha_i) sin(psi)| / r = v |sin(psi - alpha_i)| / r, so
  /// v_max(psi) = r phi'_max / max_i |sin(psi - alpha_i)|. For 120 degrees that lies between
  /// r phi'_max (towards a wheel's axis) and r phi'_max / cos(30 deg) (between two wheels).
  double max_translation_speed(double direction_rad, double max_rad_per_s) const {
    const double c = std::cos(direction_rad), s = std::sin(direction_rad);
    double largest = 0.0;
    for (const auto& row : jacobian_)
      largest = std::max(largest, std::abs(row[0] * c + row[1] * s));
    return max_rad_per_s / largest;
  }

  double wheel_radius_m() const { return wheel_radius_m_; }
  double center_to_wheel_m() const { return center_to_wheel_m_; }

 private:
  using Matrix3 = std::array<std::array<double, 3>, 3>;

  static Matrix3 invert(const Matrix3& m) {
    // Cofactor inverse; J is well conditioned for any sensible layout (det = 3 sqrt(3) L / 2r^3
    // for 120 degrees).
    Matrix3 cofactor{};
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        const int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
        cofactor[r][c] = m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1];
      }
    }
    const double det =
        m[0][0] * cofactor[0][0] + m[0][1] * cofactor[0][1] + m[0][2] * cofactor[0][2];
    if (std::abs(det) < 1e-12) throw std::invalid_argument("omni kinematics: singular layout");
    Matrix3 inverse{};
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        inverse[r][c] = cofactor[c][r] / det;
    }
    return inverse;
  }

  double wheel_radius_m_;
  double center_to_wheel_m_;
  Matrix3 jacobian_{};
  Matrix3 inverse_{};
};

}  // namespace omniflow
