#include "omni_robot_model.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "omniflow/planar_geometry.hpp"

namespace omniflow::simulation {

OmniRobotModel::OmniRobotModel(const RobotModelParameters& parameters, GroundPose start,
                               std::uint64_t seed)
    : parameters_(parameters),
      kinematics_(parameters.wheel_radius_m, parameters.center_to_wheel_m,
                  parameters.first_wheel_angle_rad),
      pose_(start),
      normal_(seed) {}

void OmniRobotModel::step(const WheelVector& command_rad_per_s, double dt_s) {
  WheelVector command = command_rad_per_s;
  // The motor controllers clamp each wheel on its own; the controller is expected to have
  // scaled the three together already, so this only bites on a bad command.
  for (double& c : command)
    c = std::clamp(c, -parameters_.max_wheel_speed_rad_per_s,
                   parameters_.max_wheel_speed_rad_per_s);
  const double lag = std::exp(-dt_s / parameters_.motor_time_constant_s);
  const double slip_keep = std::exp(-dt_s / parameters_.slip_correlation_time_s);
  const double slip_kick = parameters_.slip_stddev * std::sqrt(1.0 - slip_keep * slip_keep);
  WheelVector ground{};
  const double counts_per_rad =
      static_cast<double>(parameters_.encoder_counts_per_rev) / (2.0 * std::numbers::pi);
  for (std::size_t i = 0; i < 3; ++i) {
    const double before = wheel_speed_[i];
    wheel_speed_[i] = command[i] + (before - command[i]) * lag;
    // Exact integral of the exponential approach over the step.
    const double turned =
        command[i] * dt_s + (before - command[i]) * parameters_.motor_time_constant_s * (1.0 - lag);
    wheel_angle_[i] += turned;
    slip_[i] = slip_[i] * slip_keep + slip_kick * normal_();
    ground[i] = turned / dt_s * (1.0 + slip_[i]);
    const auto counts = static_cast<std::int64_t>(std::floor(wheel_angle_[i] * counts_per_rad));
    encoder_speed_[i] = static_cast<double>(counts - counts_[i]) / counts_per_rad / dt_s;
    counts_[i] = counts;
  }
  twist_ = kinematics_.twist(ground);
  const double mid_heading = pose_.theta_rad + 0.5 * twist_.omega_rad_per_s * dt_s;
  const PlanarVector velocity =
      world_from_robot(mid_heading, {twist_.vx_m_per_s, twist_.vz_m_per_s});
  pose_.x_m += velocity.x * dt_s;
  pose_.z_m += velocity.z * dt_s;
  pose_.theta_rad = wrap_angle(pose_.theta_rad + twist_.omega_rad_per_s * dt_s);
}

PoseSensorModel::PoseSensorModel(const PoseSensorParameters& parameters, std::uint64_t seed)
    : parameters_(parameters), normal_(seed) {}

void PoseSensorModel::advance(double dt_s) {
  const double keep = std::exp(-dt_s / parameters_.drift_correlation_time_s);
  const double kick = std::sqrt(1.0 - keep * keep);
  const std::array<double, 3> stddev{parameters_.drift_m, parameters_.drift_m,
                                     parameters_.drift_rad};
  for (std::size_t i = 0; i < 3; ++i)
    bias_[i] = bias_[i] * keep + stddev[i] * kick * normal_();
}

GroundPose PoseSensorModel::measure(const GroundPose& truth) {
  GroundPose measured;
  measured.x_m = truth.x_m + bias_[0] + parameters_.noise_m * normal_();
  measured.z_m = truth.z_m + bias_[1] + parameters_.noise_m * normal_();
  measured.theta_rad = wrap_angle(truth.theta_rad + bias_[2] + parameters_.noise_rad * normal_());
  return measured;
}

CollisionMap::CollisionMap(int width, int height, double resolution_m, double origin_x_m,
                           double origin_z_m, std::vector<bool> blocked)
    : width_(width),
      height_(height),
      resolution_m_(resolution_m),
      origin_x_m_(origin_x_m),
      origin_z_m_(origin_z_m),
      blocked_(std::move(blocked)) {}

bool CollisionMap::collides(double x_m, double z_m, double radius_m) const {
  if (empty()) return false;
  const double cx = (x_m - origin_x_m_) / resolution_m_;
  const double cz = (z_m - origin_z_m_) / resolution_m_;
  const double radius = radius_m / resolution_m_;
  const int c0 = static_cast<int>(std::floor(cx - radius));
  const int c1 = static_cast<int>(std::floor(cx + radius));
  const int r0 = static_cast<int>(std::floor(cz - radius));
  const int r1 = static_cast<int>(std::floor(cz + radius));
  for (int r = r0; r <= r1; ++r) {
    for (int c = c0; c <= c1; ++c) {
      // Distance from the disc's centre to the nearest point of cell (c, r).
      const double dx = std::max({static_cast<double>(c) - cx, 0.0, cx - (c + 1.0)});
      const double dz = std::max({static_cast<double>(r) - cz, 0.0, cz - (r + 1.0)});
      if (dx * dx + dz * dz >= radius * radius) continue;
      if (c < 0 || r < 0 || c >= width_ || r >= height_) return true;  // off the map: a wall
      if (blocked_[static_cast<std::size_t>(r) * static_cast<std::size_t>(width_) +
                   static_cast<std::size_t>(c)]) {
        return true;
      }
    }
  }
  return false;
}

}  // namespace omniflow::simulation
