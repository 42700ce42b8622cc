// omniflow's types in ROS 2's terms (REP 103, REP 105), for the ROS 2 profile.
//
// Frames. omniflow's world frame has the ground plane (x, z), y down, and a heading theta from
// +x toward +z (messages.hpp, planar_geometry.hpp). ROS 2's `map` has x and y on the ground and
// z up. The mapping (x, y, z)_map = (x, z, -y)_world is a proper rotation (determinant +1), and
// under it theta is the yaw about map's +z, counter-clockwise seen from above:
//   map.x = world.x,  map.y = world.z,  map.z = -world.y,  yaw = theta.
// The robot frame (x_R forward, z_R to the left, theta + pi/2) maps to `base_link` the same way:
// base_link.x = x_R, base_link.y = z_R. Grid cells keep their order: omniflow's row r runs
// along world z, which is map y, exactly as nav_msgs/OccupancyGrid's rows do.
//
// Stamps are omniflow's logical time (docs/scheduler.md): the time since the run began,
// as a ROS 2 graph with use_sim_time sees /clock.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>

#include "omniflow/dds/ros2_messages.hpp"
#include "omniflow/messages.hpp"
#include "omniflow/planar_geometry.hpp"

namespace omniflow::dds {

/// Frame ids the ROS 2 profile writes (REP 105 names).
struct RosFrames {
  std::string world = "map";
  std::string robot = "base_link";
  std::string camera = "camera_optical_frame";
};

inline ros2::Time ros_time(std::int64_t stamp_ns) {
  std::int64_t seconds = stamp_ns / 1'000'000'000;
  std::int64_t nanos = stamp_ns % 1'000'000'000;
  if (nanos < 0) {  // builtin_interfaces/Time: nanosec is always [0, 1e9)
    nanos += 1'000'000'000;
    --seconds;
  }
  return {static_cast<std::int32_t>(seconds), static_cast<std::uint32_t>(nanos)};
}

inline std::int64_t stamp_ns_of(const ros2::Time& time) {
  return static_cast<std::int64_t>(time.sec) * 1'000'000'000 +
         static_cast<std::int64_t>(time.nanosec);
}

inline ros2::Quaternion yaw_quaternion(double yaw_rad) {
  return {0.0, 0.0, std::sin(0.5 * yaw_rad), std::cos(0.5 * yaw_rad)};
}

/// The yaw of a rotation, and whether it is one about the vertical alone (roll and pitch under
/// `tolerance_rad`), as a ground robot's goal must be.
struct Yaw {
  double yaw_rad = 0.0;
  bool planar = false;
  bool unit = false;  ///< |q| within 1e-3 of 1
};
inline Yaw yaw_of(const ros2::Quaternion& q, double tolerance_rad = 0.01) {
  const double norm = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  Yaw out;
  out.unit = std::abs(norm - 1.0) < 1e-3;
  if (!(norm > 0.0) || !std::isfinite(norm)) return out;
  const double x = q.x / norm, y = q.y / norm, z = q.z / norm, w = q.w / norm;
  out.yaw_rad = std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
  // The tilt of the body's vertical axis: zero for a rotation about z alone.
  const double tilt = std::acos(std::clamp(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0));
  out.planar = tilt <= tolerance_rad;
  return out;
}

inline ros2::Header ros_header(const Header& header, const std::string& frame_id) {
  return {ros_time(header.stamp_ns), frame_id};
}

inline ros2::Pose ros_pose(double x_m, double z_m, double theta_rad) {
  return {{x_m, z_m, 0.0}, yaw_quaternion(theta_rad)};
}

inline ros2::PoseStamped to_ros_pose_stamped(const PlanarPose& pose, const RosFrames& frames) {
  return {ros_header(pose.header, frames.world), ros_pose(pose.x_m, pose.z_m, pose.theta_rad)};
}

/// FilterState's [x, x', z, z', theta, theta'] indices.
inline constexpr int kStateX = 0, kStateVx = 1, kStateZ = 2, kStateVz = 3, kStateTheta = 4,
                     kStateOmega = 5;

/// The pose block of a ROS 6x6 covariance over (x, y, z, roll, pitch, yaw) from the filter's.
/// z, roll and pitch are fixed by the ground plane: their rows are zero.
inline std::array<double, 36> ros_pose_covariance(const FilterState& state) {
  constexpr int kFrom[3] = {kStateX, kStateZ, kStateTheta};
  constexpr int kTo[3] = {0, 1, 5};
  std::array<double, 36> out{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      out[static_cast<std::size_t>(kTo[i] * 6 + kTo[j])] =
          state.covariance[static_cast<std::size_t>(kFrom[i] * 6 + kFrom[j])];
    }
  }
  return out;
}

inline ros2::PoseWithCovarianceStamped to_ros_pose_with_covariance(const FilterState& state,
                                                                   const RosFrames& frames) {
  ros2::PoseWithCovarianceStamped out;
  out.header = ros_header(state.header, frames.world);
  out.pose.pose = ros_pose(state.state[kStateX], state.state[kStateZ], state.state[kStateTheta]);
  out.pose.covariance = ros_pose_covariance(state);
  return out;
}

/// nav_msgs/Odometry: the pose in `map`, the twist in `base_link` (as REP 105 has it):
/// v_R = Rot(theta)^T v_W, and its covariance J C J^T with J = diag(Rot(theta)^T, 1) over
/// (x', z', theta'), to first order (theta's own uncertainty is left out of J).
inline ros2::Odometry to_ros_odometry(const FilterState& state, const RosFrames& frames) {
  ros2::Odometry out;
  out.header = ros_header(state.header, frames.world);
  out.child_frame_id = frames.robot;
  const double theta = state.state[kStateTheta];
  out.pose.pose = ros_pose(state.state[kStateX], state.state[kStateZ], theta);
  out.pose.covariance = ros_pose_covariance(state);
  const PlanarVector v_robot =
      robot_from_world(theta, {state.state[kStateVx], state.state[kStateVz]});
  out.twist.twist.linear = {v_robot.x, v_robot.z, 0.0};
  out.twist.twist.angular = {0.0, 0.0, state.state[kStateOmega]};
  const double c = std::cos(theta), s = std::sin(theta);
  const double j[3][3] = {{c, s, 0.0}, {-s, c, 0.0}, {0.0, 0.0, 1.0}};
  constexpr int kFrom[3] = {kStateVx, kStateVz, kStateOmega};
  constexpr int kTo[3] = {0, 1, 5};
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      double sum = 0.0;
      for (int k = 0; k < 3; ++k) {
        for (int l = 0; l < 3; ++l) {
          sum += j[a][k] * state.covariance[static_cast<std::size_t>(kFrom[k] * 6 + kFrom[l])] *
                 j[b][l];
        }
      }
      out.twist.covariance[static_cast<std::size_t>(kTo[a] * 6 + kTo[b])] = sum;
    }
  }
  return out;
}

/// Cell values carry over as they are: 0 free and 100 blocked in both, and omniflow's 255
/// (unknown) is the int8 -1 ROS uses for unknown.
inline ros2::OccupancyGrid to_ros_occupancy_grid(const OccupancyGrid& grid,
                                                 const RosFrames& frames) {
  ros2::OccupancyGrid out;
  out.header = ros_header(grid.header, frames.world);
  out.info.map_load_time = ros_time(grid.header.stamp_ns);
  out.info.resolution = static_cast<float>(grid.resolution_m);
  out.info.width = grid.width_cells;
  out.info.height = grid.height_cells;
  out.info.origin = ros_pose(grid.origin_x_m, grid.origin_z_m, 0.0);
  out.data.resize(grid.cells.size());
  if (!grid.cells.empty()) std::memcpy(out.data.data(), grid.cells.data(), grid.cells.size());
  return out;
}

inline ros2::Path to_ros_path(const Path& path, const RosFrames& frames) {
  ros2::Path out;
  out.header = ros_header(path.header, frames.world);
  out.poses.reserve(path.waypoints.size());
  for (const Waypoint& waypoint : path.waypoints) {
    out.poses.push_back({out.header, ros_pose(waypoint.x_m, waypoint.z_m, waypoint.theta_rad)});
  }
  return out;
}

/// sensor_msgs/Image encodings (sensor_msgs/image_encodings.hpp) of omniflow's pixel formats.
inline const char* ros_encoding(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8:
      return "mono8";
    case PixelFormat::kRgb8:
      return "rgb8";
    case PixelFormat::kMono16:
      return "mono16";
    case PixelFormat::kDepth32F:
      return "32FC1";
  }
  return "mono8";
}

inline ros2::Image to_ros_image(const Image& image, const RosFrames& frames) {
  ros2::Image out;
  out.header = ros_header(image.header, frames.camera);
  out.height = image.height_px;
  out.width = image.width_px;
  out.encoding = ros_encoding(image.format);
  out.is_bigendian = 0;
  out.step = image.stride_bytes;
  out.data = image.data;
  return out;
}

/// Wheels as joints "wheel_1".."wheel_3" (eq. 6's numbering), velocities in rad/s.
template <class Wheels>
ros2::JointState to_ros_joint_state(const Wheels& wheels, const RosFrames& frames) {
  ros2::JointState out;
  out.header = ros_header(wheels.header, frames.robot);
  out.name = {"wheel_1", "wheel_2", "wheel_3"};
  out.velocity.assign(wheels.wheel_rad_per_s.begin(), wheels.wheel_rad_per_s.end());
  return out;
}

}  // namespace omniflow::dds
