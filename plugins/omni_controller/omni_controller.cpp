// The omni_controller node: path + estimated pose in, wheel commands and tracking status out
// (README.md).
#include <algorithm>
#include <cmath>
#include <optional>

#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/omni_kinematics.hpp"
#include "omniflow/plugin.hpp"
#include "path_tracker.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"speed_m_per_s", ParamType::kDouble, "m/s", "0.3", 0.0, 10.0, nullptr,
     "kp1: translation speed toward the next cell centre"},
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
     "Limit on the change of the commanded velocity (slew rate)"},
    {"max_angular_acceleration_rad_per_s2", ParamType::kDouble, "rad/s^2", "4.0", 1e-3, 1e4,
     nullptr, "Limit on the change of the commanded turn rate"},
    {"max_wheel_speed_rad_per_s", ParamType::kDouble, "rad/s", "20.0", 1e-3, 1e4, nullptr,
     "Wheel speed limit; commands are scaled together to respect it"},
};
constexpr auto kParams = omniflow::join_params(kOwnParams, omniflow::kOmniGeometryParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"path", PortDirection::kInput, omniflow::Path::kTypeName, true, "Planned path, world frame"},
    {"pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true,
     "Estimated pose, world frame"},
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, false,
     "Map updates: a path through a newly blocked cell is re-planned"},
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
    dt_s_ = static_cast<double>(context.period_ns()) * 1e-9;
    max_speed_step_ = p.get_double("max_acceleration_m_per_s2") * dt_s_;
    max_rate_step_ = p.get_double("max_angular_acceleration_rad_per_s2") * dt_s_;
    omniflow::control::TrackerParameters tracker;
    tracker.speed_m_per_s = p.get_double("speed_m_per_s");
    tracker.heading_gain_per_s = p.get_double("heading_gain_per_s");
    tracker.max_rate_rad_per_s = p.get_double("max_rate_rad_per_s");
    tracker.arrival_radius_m = p.get_double("arrival_radius_m");
    tracker.heading_tolerance_rad = p.get_double("heading_tolerance_rad");
    tracker.approach_time_s = p.get_double("approach_time_s");
    tracker.max_deviation_m = p.get_double("max_deviation_m");
    tracker.path_clearance_m = p.get_double("path_clearance_m");
    tracker_.emplace(tracker);
    kinematics_.emplace(omniflow::omni_kinematics_from(p));
    max_wheel_speed_ = p.get_double("max_wheel_speed_rad_per_s");
    path_in_ = context.input<omniflow::Path>("path");
    pose_in_ = context.input<omniflow::PlanarPose>("pose");
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    command_out_ = context.output<omniflow::WheelCommand>("command");
    twist_out_ = context.output<omniflow::PlanarTwist>("twist");
    status_out_ = context.output<omniflow::TrackingStatus>("status");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    omniflow::control::PathTracker& tracker = *tracker_;
    if (path_in_.fresh()) {
      const omniflow::Path& path = *path_in_.get();
      path_sequence_ = path.header.sequence_number;
      if (path.status == omniflow::PathStatus::kValid) {
        tracker.set_path(path.waypoints);
      } else {
        tracker.set_no_path();
      }
    }
    const omniflow::PlanarPose* pose = pose_in_.get();
    if (grid_in_.fresh() && pose != nullptr &&
        tracker.remaining_path_blocked(*grid_in_.get(), pose->x_m, pose->z_m)) {
      tracker.request_replan();
    }
    omniflow::control::TrackerCommand command;
    if (pose != nullptr) command = tracker.update(pose->x_m, pose->z_m, pose->theta_rad);
    command.state = tracker.state();
    limit_acceleration(command.twist);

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
    previous_ = applied;
    return omniflow::Status::ok();
  }

 private:
  /// Slew-rate limit toward the tracker's wish: a loaded base cannot jump in speed, and the
  /// filter's constant-velocity model (eq. 8) stays true to the motion.
  void limit_acceleration(omniflow::BodyTwist& wanted) const {
    const double dvx = wanted.vx_m_per_s - previous_.vx_m_per_s;
    const double dvz = wanted.vz_m_per_s - previous_.vz_m_per_s;
    const double step = std::hypot(dvx, dvz);
    if (step > max_speed_step_) {
      wanted.vx_m_per_s = previous_.vx_m_per_s + dvx * max_speed_step_ / step;
      wanted.vz_m_per_s = previous_.vz_m_per_s + dvz * max_speed_step_ / step;
    }
    wanted.omega_rad_per_s =
        std::clamp(wanted.omega_rad_per_s, previous_.omega_rad_per_s - max_rate_step_,
                   previous_.omega_rad_per_s + max_rate_step_);
  }

  std::optional<omniflow::control::PathTracker> tracker_;
  std::optional<omniflow::OmniKinematics> kinematics_;
  double max_wheel_speed_ = 20.0;
  double dt_s_ = 0.01;
  double max_speed_step_ = 0.0;
  double max_rate_step_ = 0.0;
  omniflow::BodyTwist previous_;
  std::uint32_t path_sequence_ = 0;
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
