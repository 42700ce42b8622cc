// The omni_controller node: path + estimated pose in, wheel commands and tracking status out
// (README.md).
#include <algorithm>
#include <cmath>
#include <optional>

#include <fmt/format.h>

#include "acceleration_limit.hpp"
#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/omni_kinematics.hpp"
#include "omniflow/plugin.hpp"
#include "path_tracker.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"speed_m_per_s", ParamType::kDouble, "m/s", "0.3", 0.0, 10.0, nullptr,
     "kp1: translation speed toward the next cell centre; at most the fastest forward speed of "
     "eq. 6 with max_wheel_speed_rad_per_s (1.155 m/s for the prototype), refused above"},
    {"heading_gain_per_s", ParamType::kDouble, "1/s", "3.0", 0.0, 100.0, nullptr,
     "kp2: omega = kp2 * e_theta"},
    {"max_rate_rad_per_s", ParamType::kDouble, "rad/s", "1.5", 0.0, 100.0, nullptr,
     "Limit on |omega|"},
    {"arrival_radius_m", ParamType::kDouble, "m", "0.03", 1e-4, 10.0, nullptr,
     "r: a cell centre is reached inside this radius"},
    {"heading_tolerance_rad", ParamType::kDouble, "rad", "0.05", 1e-4, 3.2, nullptr,
     "beta: rotation toward the next cell ends within +-beta"},
    {"approach_time_s", ParamType::kDouble, "s", "0.5", 1e-3, 100.0, nullptr,
     "Before a stop the speed is at most distance / this"},
    {"max_deviation_m", ParamType::kDouble, "m", "0.3", 0.0, 100.0, nullptr,
     "Further than this from the path segment: ask for a new plan"},
    {"path_clearance_m", ParamType::kDouble, "m", "0.0", 0.0, 10.0, nullptr,
     "A new map in which a disc of this radius (the footprint) about a remaining waypoint "
     "overlaps an obstacle asks for a new plan, unless the robot is already against it; 0: only "
     "an obstacle under a waypoint"},
    {"max_acceleration_m_per_s2", ParamType::kDouble, "m/s^2", "1.0", 1e-3, 1e3, nullptr,
     "Limit on the change of the commanded velocity in the world frame (slew rate); the tracker "
     "brakes for its stops at 0.4 of it"},
    {"max_angular_acceleration_rad_per_s2", ParamType::kDouble, "rad/s^2", "4.0", 1e-3, 1e4,
     nullptr, "Limit on the change of the commanded turn rate"},
    {"max_wheel_speed_rad_per_s", ParamType::kDouble, "rad/s", "33.333333333333336", 1e-3, 1e4,
     nullptr, "Wheel speed limit; commands are scaled together to respect it"},
};
constexpr auto kParams = omniflow::join_params(kOwnParams, omniflow::kOmniGeometryParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"path", PortDirection::kInput, omniflow::Path::kTypeName, true,
     "Planned path, world frame: one of status valid or approach is driven, any other stops the "
     "robot (no path)"},
    {"pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true,
     "Estimated pose, world frame"},
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, false,
     "Map updates: a path through a newly blocked cell is re-planned"},
    {"remote", PortDirection::kInput, omniflow::RemoteCommand::kTypeName, false,
     "Remote commands (remote_commands): stop zeroes the wheels in this tick and holds them "
     "until resume; cancel drops the path"},
    {"command", PortDirection::kOutput, omniflow::WheelCommand::kTypeName, false,
     "Wheel speeds phi'_1..3 (eq. 6), rad/s"},
    {"twist", PortDirection::kOutput, omniflow::PlanarTwist::kTypeName, false,
     "Commanded body twist after saturation, robot frame"},
    {"status", PortDirection::kOutput, omniflow::TrackingStatus::kTypeName, false,
     "State of the tracker, every tick"},
};

class OmniController final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (context.period_ns() <= 0) {
      return omniflow::Status::error("omni_controller runs at a fixed rate: give it rate_hz");
    }
    const double period_s = static_cast<double>(context.period_ns()) * 1e-9;
    const double max_acceleration = p.get_double("max_acceleration_m_per_s2");
    acceleration_limit_.emplace(max_acceleration,
                                p.get_double("max_angular_acceleration_rad_per_s2"), period_s);
    kinematics_.emplace(omniflow::omni_kinematics_from(p));
    max_wheel_speed_ = p.get_double("max_wheel_speed_rad_per_s");
    // The tracker drives forward along its segments: a kp1 that the wheels cannot give there
    // would be a speed the robot never reaches, and a braking distance planned for the wrong
    // speed.
    const double forward_limit = kinematics_->max_translation_speed(0.0, max_wheel_speed_);
    const double speed = p.get_double("speed_m_per_s");
    if (speed > forward_limit * (1.0 + 1e-9)) {
      return omniflow::Status::error(
          fmt::format("speed_m_per_s = {:g} m/s is more than the wheels can give: eq. 6 with "
                      "max_wheel_speed_rad_per_s = {:g} rad/s, wheel_radius_m = {:g} m and "
                      "first_wheel_angle_rad = {:g} rad allows at most {:.4f} m/s forward",
                      speed, max_wheel_speed_, kinematics_->wheel_radius_m(),
                      p.get_double("first_wheel_angle_rad"), forward_limit));
    }
    omniflow::control::TrackerParameters tracker;
    tracker.speed_m_per_s = speed;
    // So that the slew limit never cuts a braking the tracker counted on (path_tracker.hpp).
    tracker.braking_deceleration_m_per_s2 = 0.4 * max_acceleration;
    tracker.heading_gain_per_s = p.get_double("heading_gain_per_s");
    tracker.max_rate_rad_per_s = p.get_double("max_rate_rad_per_s");
    tracker.arrival_radius_m = p.get_double("arrival_radius_m");
    tracker.heading_tolerance_rad = p.get_double("heading_tolerance_rad");
    tracker.approach_time_s = p.get_double("approach_time_s");
    tracker.max_deviation_m = p.get_double("max_deviation_m");
    tracker.path_clearance_m = p.get_double("path_clearance_m");
    tracker_.emplace(tracker);
    path_in_ = context.input<omniflow::Path>("path");
    pose_in_ = context.input<omniflow::PlanarPose>("pose");
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    remote_in_ = context.input<omniflow::RemoteCommand>("remote");
    command_out_ = context.output<omniflow::WheelCommand>("command");
    twist_out_ = context.output<omniflow::PlanarTwist>("twist");
    status_out_ = context.output<omniflow::TrackingStatus>("status");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    omniflow::control::PathTracker& tracker = *tracker_;
    const omniflow::PlanarPose* pose = pose_in_.get();
    if (path_in_.fresh()) {
      const omniflow::Path& path = *path_in_.get();
      path_sequence_ = path.header.sequence_number;
      // An approach toward a blocked goal is driven as any path; the mission tells its end from
      // the goal's.
      if (path.status != omniflow::PathStatus::kValid &&
          path.status != omniflow::PathStatus::kApproach) {
        tracker.set_no_path();
      } else if (pose != nullptr) {
        tracker.set_path(path.waypoints, pose->x_m, pose->z_m, pose->theta_rad);
      } else {
        tracker.set_path(path.waypoints);
      }
    }
    if (grid_in_.fresh() && pose != nullptr &&
        tracker.remaining_path_blocked(*grid_in_.get(), pose->x_m, pose->z_m)) {
      tracker.request_replan();
    }
    if (remote_in_.fresh()) {
      switch (remote_in_.get()->kind) {
        case omniflow::RemoteCommandKind::kStop:
          stopped_ = true;
          break;
        case omniflow::RemoteCommandKind::kResume:
          stopped_ = false;
          break;
        case omniflow::RemoteCommandKind::kCancel:
          tracker.cancel();
          break;
        default:  // a goal reaches the tracker as a path; it does not undo a stop
          break;
      }
    }
    omniflow::control::TrackerCommand command;
    if (stopped_) {
      // Zero now, past the slew limit: a stop is a stop. The limiter restarts from rest.
      command.state = omniflow::TrackingState::kStopped;
    } else {
      if (pose != nullptr) command = tracker.update(pose->x_m, pose->z_m, pose->theta_rad);
      command.state = tracker.state();
      command.twist = acceleration_limit_->limit(command.twist);
    }

    omniflow::WheelVector wheels = kinematics_->wheel_speeds(command.twist);
    // One factor for all three wheels keeps the direction of motion (and turn) as planned.
    omniflow::OmniKinematics::saturate(wheels, max_wheel_speed_);
    const auto sequence = static_cast<std::uint32_t>(context.release_index);
    omniflow::WheelCommand& out = command_out_.write();
    out.header = {context.time_ns, sequence, omniflow::Frame::kRobot};
    out.wheel_rad_per_s = wheels;
    const omniflow::BodyTwist applied = kinematics_->twist(wheels);
    omniflow::PlanarTwist& twist = twist_out_.write();
    twist.header = out.header;
    twist.vx_m_per_s = applied.vx_m_per_s;
    twist.vz_m_per_s = applied.vz_m_per_s;
    twist.omega_rad_per_s = applied.omega_rad_per_s;
    omniflow::TrackingStatus& status = status_out_.write();
    status.header = {context.time_ns, sequence, omniflow::Frame::kWorld};
    status.state = command.state;
    status.path_sequence = path_sequence_;
    status.waypoint_index = command.waypoint_index;
    status.replan_requests = tracker.replan_requests();
    status.distance_to_target_m = command.distance_to_target_m;
    status.cross_track_error_m = command.cross_track_error_m;
    // A loaded base cannot jump in speed, and the filter's constant-velocity model (eq. 8)
    // stays true to the motion.
    acceleration_limit_->commit(applied);
    return omniflow::Status::ok();
  }

 private:
  std::optional<omniflow::control::PathTracker> tracker_;
  std::optional<omniflow::OmniKinematics> kinematics_;
  std::optional<omniflow::control::AccelerationLimit> acceleration_limit_;
  double max_wheel_speed_ = 20.0;
  std::uint32_t path_sequence_ = 0;
  bool stopped_ = false;
  omniflow::Input<omniflow::RemoteCommand> remote_in_;
  omniflow::Input<omniflow::Path> path_in_;
  omniflow::Input<omniflow::PlanarPose> pose_in_;
  omniflow::Input<omniflow::OccupancyGrid> grid_in_;
  omniflow::Output<omniflow::WheelCommand> command_out_;
  omniflow::Output<omniflow::PlanarTwist> twist_out_;
  omniflow::Output<omniflow::TrackingStatus> status_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(OmniController, "omni_controller", "0.1.0",
                "Path tracking of Fig. 4 with omni-wheel kinematics (eq. 6) and re-planning",
                kParams, kPorts)
