// What a graph file may ask of DDS publishing: the ROS 2 twin of each omniflow type, and the
// quality of service each kind of topic gets by default. Plain data, with no DDS dependency, so
// that `omniflow check` validates a graph's `dds:` section without loading Cyclone DDS; the
// converters in framework/dds implement exactly these rows (test_dds.cpp checks every one).
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace omniflow::dds {

/// An omniflow type and a ROS 2 message it can be published as. The first row of a type is its
/// default ROS 2 type.
struct RosTwin {
  std::string_view omniflow_type;  ///< MessageTypeInfo::name, "omniflow.PlanarPose"
  std::string_view ros_type;       ///< As ROS 2 names it: "geometry_msgs/msg/PoseStamped"
};

inline constexpr RosTwin kRosTwins[] = {
    {"omniflow.PlanarPose", "geometry_msgs/msg/PoseStamped"},
    {"omniflow.FilterState", "nav_msgs/msg/Odometry"},
    {"omniflow.FilterState", "geometry_msgs/msg/PoseWithCovarianceStamped"},
    {"omniflow.OccupancyGrid", "nav_msgs/msg/OccupancyGrid"},
    {"omniflow.Path", "nav_msgs/msg/Path"},
    {"omniflow.Image", "sensor_msgs/msg/Image"},
    {"omniflow.WheelSpeeds", "sensor_msgs/msg/JointState"},
    {"omniflow.WheelCommand", "sensor_msgs/msg/JointState"},
};

/// The default ROS 2 type of an omniflow type, or nothing when ROS 2 has no twin for it.
inline std::optional<std::string_view> default_ros_type(std::string_view omniflow_type) {
  for (const RosTwin& twin : kRosTwins) {
    if (twin.omniflow_type == omniflow_type) return twin.ros_type;
  }
  return std::nullopt;
}

inline bool is_ros_twin(std::string_view omniflow_type, std::string_view ros_type) {
  for (const RosTwin& twin : kRosTwins) {
    if (twin.omniflow_type == omniflow_type && twin.ros_type == ros_type) return true;
  }
  return false;
}

/// Topics whose latest sample is what a late joiner needs at once (Nav2's map_server QoS):
/// reliable, transient-local, keep-last 1. Everything else is a stream: best-effort, volatile.
inline bool is_latched_by_default(std::string_view omniflow_type) {
  return omniflow_type == "omniflow.OccupancyGrid" || omniflow_type == "omniflow.Path";
}

/// Types whose samples run to megabytes: their queue is larger, and a second publisher thread
/// writes them so that a map never holds up the state.
inline bool is_bulk(std::string_view omniflow_type) {
  return omniflow_type == "omniflow.OccupancyGrid" || omniflow_type == "omniflow.Image" ||
         omniflow_type == "omniflow.PointSet" || omniflow_type == "omniflow.Path";
}

}  // namespace omniflow::dds
