// The ROS 2 messages of framework/idl/ros2_messages.idl as C++ value types, so that cdr.hpp
// serialises them exactly as it does omniflow's own: one visit() list per type, in the .msg
// field order. test_dds.cpp checks each against Cyclone's compiled descriptor of the IDL, so the
// two definitions cannot drift apart.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace omniflow::ros2 {

struct Time {
  static constexpr std::string_view kIdlName = "builtin_interfaces::msg::dds_::Time_";
  std::int32_t sec = 0;
  std::uint32_t nanosec = 0;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("sec", sec);
    v("nanosec", nanosec);
  }
};

struct Header {
  static constexpr std::string_view kIdlName = "std_msgs::msg::dds_::Header_";
  Time stamp;
  std::string frame_id;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("stamp", stamp);
    v("frame_id", frame_id);
  }
};

struct Point {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::Point_";
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("x", x);
    v("y", y);
    v("z", z);
  }
};

struct Quaternion {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::Quaternion_";
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  double w = 1.0;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("x", x);
    v("y", y);
    v("z", z);
    v("w", w);
  }
};

struct Vector3 {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::Vector3_";
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("x", x);
    v("y", y);
    v("z", z);
  }
};

struct Pose {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::Pose_";
  Point position;
  Quaternion orientation;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("position", position);
    v("orientation", orientation);
  }
};

struct PoseStamped {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::PoseStamped_";
  Header header;
  Pose pose;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("pose", pose);
  }
};

struct PoseWithCovariance {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::PoseWithCovariance_";
  Pose pose;
  std::array<double, 36> covariance{};  ///< Row-major over (x, y, z, roll, pitch, yaw).
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("pose", pose);
    v("covariance", covariance);
  }
};

struct PoseWithCovarianceStamped {
  static constexpr std::string_view kIdlName =
      "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_";
  Header header;
  PoseWithCovariance pose;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("pose", pose);
  }
};

struct Twist {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::Twist_";
  Vector3 linear;
  Vector3 angular;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("linear", linear);
    v("angular", angular);
  }
};

struct TwistWithCovariance {
  static constexpr std::string_view kIdlName = "geometry_msgs::msg::dds_::TwistWithCovariance_";
  Twist twist;
  std::array<double, 36> covariance{};
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("twist", twist);
    v("covariance", covariance);
  }
};

struct Odometry {
  static constexpr std::string_view kIdlName = "nav_msgs::msg::dds_::Odometry_";
  Header header;
  std::string child_frame_id;
  PoseWithCovariance pose;    ///< In header.frame_id.
  TwistWithCovariance twist;  ///< In child_frame_id.
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("child_frame_id", child_frame_id);
    v("pose", pose);
    v("twist", twist);
  }
};

struct MapMetaData {
  static constexpr std::string_view kIdlName = "nav_msgs::msg::dds_::MapMetaData_";
  Time map_load_time;
  float resolution = 0.0F;
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  Pose origin;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("map_load_time", map_load_time);
    v("resolution", resolution);
    v("width", width);
    v("height", height);
    v("origin", origin);
  }
};

struct OccupancyGrid {
  static constexpr std::string_view kIdlName = "nav_msgs::msg::dds_::OccupancyGrid_";
  Header header;
  MapMetaData info;
  std::vector<std::int8_t> data;  ///< Row-major from the origin; 0-100, -1 unknown.
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("info", info);
    v("data", data);
  }
};

struct Path {
  static constexpr std::string_view kIdlName = "nav_msgs::msg::dds_::Path_";
  Header header;
  std::vector<PoseStamped> poses;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("poses", poses);
  }
};

struct Image {
  static constexpr std::string_view kIdlName = "sensor_msgs::msg::dds_::Image_";
  Header header;
  std::uint32_t height = 0;
  std::uint32_t width = 0;
  std::string encoding;
  std::uint8_t is_bigendian = 0;
  std::uint32_t step = 0;
  std::vector<std::uint8_t> data;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("height", height);
    v("width", width);
    v("encoding", encoding);
    v("is_bigendian", is_bigendian);
    v("step", step);
    v("data", data);
  }
};

struct JointState {
  static constexpr std::string_view kIdlName = "sensor_msgs::msg::dds_::JointState_";
  Header header;
  std::vector<std::string> name;
  std::vector<double> position;
  std::vector<double> velocity;
  std::vector<double> effort;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("name", name);
    v("position", position);
    v("velocity", velocity);
    v("effort", effort);
  }
};

}  // namespace omniflow::ros2
