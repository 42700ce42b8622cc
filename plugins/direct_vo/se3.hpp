// SE(3) and the level camera's geometry, as direct VO needs them (eq. 1).
#pragma once

#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace omniflow::direct_vo {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// A rigid transform b_T_a: maps points from frame a to frame b, x_b = R x_a + t (eq. 1).
struct SE3 final {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  static SE3 identity() { return {}; }

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
  SE3 operator*(const SE3& other) const {
    return {rotation * other.rotation, rotation * other.translation + translation};
  }
  /// Eq. 4's T^-1 = [R^T, -R^T t].
  SE3 inverse() const {
    const Eigen::Matrix3d rt = rotation.transpose();
    return {rt, -rt * translation};
  }
  /// The same rotation with its translation multiplied by s: a change of the map's unit.
  SE3 scaled(double s) const { return {rotation, translation * s}; }

  /// exp of the Lie algebra element delta = (v, omega) in se(3): T = exp(delta) (section II.A).
  static SE3 exp(const Vector6d& delta) {
    const Eigen::Vector3d v = delta.head<3>();
    const Eigen::Vector3d omega = delta.tail<3>();
    const double theta = omega.norm();
    Eigen::Matrix3d hat;
    hat << 0, -omega.z(), omega.y(), omega.z(), 0, -omega.x(), -omega.y(), omega.x(), 0;
    double a, b, c;  // sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3, by series near zero
    if (theta < 1e-5) {
      const double t2 = theta * theta;
      a = 1.0 - t2 / 6.0;
      b = 0.5 - t2 / 24.0;
      c = 1.0 / 6.0 - t2 / 120.0;
    } else {
      a = std::sin(theta) / theta;
      b = (1.0 - std::cos(theta)) / (theta * theta);
      c = (theta - std::sin(theta)) / (theta * theta * theta);
    }
    const Eigen::Matrix3d hat2 = hat * hat;
    SE3 result;
    result.rotation = Eigen::Matrix3d::Identity() + a * hat + b * hat2;
    result.translation = (Eigen::Matrix3d::Identity() + b * hat + c * hat2) * v;
    return result;
  }

  /// Re-orthonormalises R after many products, through its quaternion.
  void normalize() { rotation = Eigen::Quaterniond(rotation).normalized().toRotationMatrix(); }

  /// Rotation angle in radians.
  double angle() const { return std::acos(std::clamp((rotation.trace() - 1.0) * 0.5, -1.0, 1.0)); }
};

/// A robot's pose on the ground plane of the world frame (messages.hpp): x, z, heading theta.
struct GroundPose final {
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;
};

/// world_T_camera of the level camera at the robot's centre, height h above the floor
/// (plugins/camera_sim/README.md): camera axes x_c = (sin t, 0, -cos t), y_c = (0, 1, 0),
/// z_c = (cos t, 0, sin t) as columns, optical centre (x, -h, z).
inline SE3 camera_pose_in_world(const GroundPose& pose, double camera_height_m) {
  const double c = std::cos(pose.theta_rad), s = std::sin(pose.theta_rad);
  SE3 result;
  result.rotation << s, 0, c, 0, 1, 0, -c, 0, s;
  result.translation = {pose.x_m, -camera_height_m, pose.z_m};
  return result;
}

/// Eq. 7 read with atan2: the robot's planar pose from world_T_camera. The optical axis
/// N_r = R (0, 0, 1) gives the heading; the paper's arcsin(z_N / |N|) covers only half the circle
/// it claims, (-pi, pi], so atan2(z_N, x_N) is used.
inline GroundPose ground_pose_of_camera(const SE3& world_from_camera) {
  const Eigen::Vector3d axis = world_from_camera.rotation.col(2);
  return {world_from_camera.translation.x(), world_from_camera.translation.z(),
          std::atan2(axis.z(), axis.x())};
}

}  // namespace omniflow::direct_vo
