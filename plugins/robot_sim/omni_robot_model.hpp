// The simulated TOMR: wheel motors, wheel slip, encoders, a stand-in pose sensor and collision
// checks, as plain classes (no framework), driven by the robot_sim node.
#pragma once

#include <cstdint>
#include <vector>

#include "omniflow/omni_kinematics.hpp"
#include "omniflow/random.hpp"

namespace omniflow::simulation {

/// Pose of the robot on the ground plane, world frame.
struct GroundPose {
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;
};

struct RobotModelParameters {
  double wheel_radius_m = 0.03;  ///< the paper's 60 mm wheel
  double center_to_wheel_m = 0.20;
  double first_wheel_angle_rad = OmniKinematics::kDefaultFirstWheelAngleRad;
  double max_wheel_speed_rad_per_s = 100.0 / 3.0;  ///< r phi'_max = 1 m/s
  double motor_time_constant_s = 0.03;
  double slip_stddev = 0.02;  ///< Relative; stationary std of each wheel's slip.
  double slip_correlation_time_s = 0.5;
  std::int64_t encoder_counts_per_rev = 65536;
};

/// Three motors, each a first-order lag toward its (saturated) command,
///
///     phi'_i(t + dt) = c_i + (phi'_i(t) - c_i) exp(-dt / tau),
///
/// and wheels that slip: the ground sees phi'_i (1 + s_i), where s_i is a first-order
/// Gauss-Markov process (std slip_stddev, correlation time T_s):
///
///     s_i(t + dt) = s_i(t) exp(-dt / T_s) + slip_stddev sqrt(1 - exp(-2 dt / T_s)) n,  n ~ N(0,1).
///
/// The body twist follows from eq. 6 inverted, and the pose integrates it at the mid-step
/// heading. Encoders count the wheel's own rotation (they do not see slip), quantised to
/// encoder_counts_per_rev per turn, and report the speed as counts per step.
class OmniRobotModel final {
 public:
  OmniRobotModel(const RobotModelParameters& parameters, GroundPose start, std::uint64_t seed);

  void step(const WheelVector& command_rad_per_s, double dt_s);

  const GroundPose& pose() const { return pose_; }
  /// The twist the ground saw over the last step, robot frame.
  const BodyTwist& twist() const { return twist_; }
  const WheelVector& wheel_speeds() const { return wheel_speed_; }
  /// Speeds from the encoder count differences over the last step.
  const WheelVector& encoder_speeds() const { return encoder_speed_; }
  const OmniKinematics& kinematics() const { return kinematics_; }

 private:
  RobotModelParameters parameters_;
  OmniKinematics kinematics_;
  GroundPose pose_;
  BodyTwist twist_;
  WheelVector wheel_speed_{};
  WheelVector wheel_angle_{};
  WheelVector slip_{};
  std::array<std::int64_t, 3> counts_{};
  WheelVector encoder_speed_{};
  StandardNormal normal_;
};

struct PoseSensorParameters {
  double noise_m = 0.01;
  double noise_rad = 0.01;
  double drift_m = 0.005;  ///< Stationary std of the slowly varying position bias.
  double drift_rad = 0.005;
  double drift_correlation_time_s = 30.0;
};

/// Stand-in for visual odometry until it lands: the true pose plus white noise plus a slowly
/// varying (Gauss-Markov) bias, the signature of a drifting but map-anchored localiser.
class PoseSensorModel final {
 public:
  PoseSensorModel(const PoseSensorParameters& parameters, std::uint64_t seed);
  /// Advances the bias by dt (call every step).
  void advance(double dt_s);
  GroundPose measure(const GroundPose& truth);

 private:
  PoseSensorParameters parameters_;
  std::array<double, 3> bias_{};
  StandardNormal normal_;
};

/// Blocked cells of an occupancy grid, for the footprint check.
class CollisionMap final {
 public:
  CollisionMap() = default;
  CollisionMap(int width, int height, double resolution_m, double origin_x_m, double origin_z_m,
               std::vector<bool> blocked);
  bool empty() const { return width_ == 0; }
  /// True when the disc of `radius_m` around (x, z) overlaps a blocked cell, or leaves the map.
  bool collides(double x_m, double z_m, double radius_m) const;

 private:
  int width_ = 0;
  int height_ = 0;
  double resolution_m_ = 1.0;
  double origin_x_m_ = 0.0;
  double origin_z_m_ = 0.0;
  std::vector<bool> blocked_;
};

}  // namespace omniflow::simulation
