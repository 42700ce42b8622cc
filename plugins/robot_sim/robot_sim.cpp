// The robot_sim node: wheel commands in; true pose, encoder speeds, a simulated pose sensor and
// collisions out (README.md).
#include <cmath>
#include <optional>

#include <fmt/format.h>

#include "omni_robot_model.hpp"
#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace simulation = omniflow::simulation;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"footprint_radius_m", ParamType::kDouble, "m", "0.30", 0.0, 10.0, nullptr,
     "Radius of the body, for collisions"},
    {"start_x_m", ParamType::kDouble, "m", "0.0", -1e6, 1e6, nullptr, "Initial x, world"},
    {"start_z_m", ParamType::kDouble, "m", "0.0", -1e6, 1e6, nullptr, "Initial z, world"},
    {"start_theta_rad", ParamType::kDouble, "rad", "0.0", -10.0, 10.0, nullptr,
     "Initial heading, world"},
    {"max_wheel_speed_rad_per_s", ParamType::kDouble, "rad/s", "33.333333333333336", 0.0, 1e4,
     nullptr, "Motor speed limit"},
    {"motor_time_constant_s", ParamType::kDouble, "s", "0.03", 1e-6, 10.0, nullptr,
     "First-order lag of each motor"},
    {"slip_stddev", ParamType::kDouble, "", "0.02", 0.0, 1.0, nullptr,
     "Relative wheel slip, stationary standard deviation"},
    {"slip_correlation_time_s", ParamType::kDouble, "s", "0.5", 1e-6, 1e6, nullptr,
     "How long slip stays correlated"},
    {"encoder_counts_per_rev", ParamType::kInt, "", "65536", 1, 1e12, nullptr,
     "Encoder counts per wheel turn (after the gearbox)"},
    {"pose_rate_hz", ParamType::kDouble, "Hz", "60.0", 0.0, 1e4, nullptr,
     "Simulated pose sensor rate (0 turns it off)"},
    {"pose_noise_m", ParamType::kDouble, "m", "0.01", 0.0, 10.0, nullptr,
     "Pose sensor white noise on x and z"},
    {"pose_noise_rad", ParamType::kDouble, "rad", "0.01", 0.0, 10.0, nullptr,
     "Pose sensor white noise on theta"},
    {"pose_drift_m", ParamType::kDouble, "m", "0.005", 0.0, 10.0, nullptr,
     "Stationary std of the slow position bias"},
    {"pose_drift_rad", ParamType::kDouble, "rad", "0.005", 0.0, 10.0, nullptr,
     "Stationary std of the slow heading bias"},
    {"pose_drift_correlation_time_s", ParamType::kDouble, "s", "30.0", 1e-3, 1e9, nullptr,
     "How slowly the bias changes"},
};
constexpr auto kParams = omniflow::join_params(kOwnParams, omniflow::kOmniGeometryParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"command", PortDirection::kInput, omniflow::WheelCommand::kTypeName, false,
     "Wheel speed commands; zero until the first arrives"},
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, false,
     "Map of the world for collision checks"},
    {"true_pose", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "Ground truth, world frame, every tick"},
    {"wheel_speeds", PortDirection::kOutput, omniflow::WheelSpeeds::kTypeName, false,
     "Quantised encoder speeds, every tick"},
    {"pose_sensor", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "SIMULATED pose sensor (noise and drift), world frame, at pose_rate_hz"},
    {"collisions", PortDirection::kOutput, omniflow::Scalar::kTypeName, false,
     "Count of contacts so far, published when a new contact begins"},
};

class RobotSim final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (context.period_ns() <= 0) {
      return omniflow::Status::error("robot_sim integrates at a fixed rate: give it rate_hz");
    }
    period_ns_ = context.period_ns();
    dt_s_ = static_cast<double>(period_ns_) * 1e-9;
    simulation::RobotModelParameters robot;
    robot.wheel_radius_m = p.get_double("wheel_radius_m");
    robot.center_to_wheel_m = p.get_double("center_to_wheel_m");
    robot.first_wheel_angle_rad = p.get_double("first_wheel_angle_rad");
    robot.max_wheel_speed_rad_per_s = p.get_double("max_wheel_speed_rad_per_s");
    robot.motor_time_constant_s = p.get_double("motor_time_constant_s");
    robot.slip_stddev = p.get_double("slip_stddev");
    robot.slip_correlation_time_s = p.get_double("slip_correlation_time_s");
    robot.encoder_counts_per_rev = p.get_int("encoder_counts_per_rev");
    const simulation::GroundPose start{p.get_double("start_x_m"), p.get_double("start_z_m"),
                                       p.get_double("start_theta_rad")};
    // Two generators from the node's seed, so turning the sensor off does not change motion.
    model_.emplace(robot, start, context.seed());
    simulation::PoseSensorParameters sensor;
    sensor.noise_m = p.get_double("pose_noise_m");
    sensor.noise_rad = p.get_double("pose_noise_rad");
    sensor.drift_m = p.get_double("pose_drift_m");
    sensor.drift_rad = p.get_double("pose_drift_rad");
    sensor.drift_correlation_time_s = p.get_double("pose_drift_correlation_time_s");
    sensor_.emplace(sensor, context.seed() ^ 0x9e3779b97f4a7c15ULL);
    pose_rate_hz_ = p.get_double("pose_rate_hz");
    footprint_radius_m_ = p.get_double("footprint_radius_m");
    command_in_ = context.input<omniflow::WheelCommand>("command");
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    true_pose_out_ = context.output<omniflow::PlanarPose>("true_pose");
    wheels_out_ = context.output<omniflow::WheelSpeeds>("wheel_speeds");
    sensor_out_ = context.output<omniflow::PlanarPose>("pose_sensor");
    collisions_out_ = context.output<omniflow::Scalar>("collisions");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    if (grid_in_.fresh()) load_map(*grid_in_.get());
    const auto sequence = static_cast<std::uint32_t>(context.release_index);
    // The first tick reports the initial state; every later one has integrated one period.
    if (context.release_index > 0) {
      const omniflow::WheelCommand* command = command_in_.get();
      model_->step(command != nullptr ? command->wheel_rad_per_s : omniflow::WheelVector{}, dt_s_);
      sensor_->advance(dt_s_);
    }
    const simulation::GroundPose& pose = model_->pose();
    publish_pose(true_pose_out_.write(), pose, context.time_ns, sequence);
    omniflow::WheelSpeeds& wheels = wheels_out_.write();
    wheels.header = {context.time_ns, sequence, omniflow::Frame::kRobot};
    wheels.wheel_rad_per_s = model_->encoder_speeds();
    if (pose_rate_hz_ > 0.0 && sensor_due(context.release_index)) {
      publish_pose(sensor_out_.write(), sensor_->measure(pose), context.time_ns, pose_samples_++);
    }
    const bool touching = collision_map_.collides(pose.x_m, pose.z_m, footprint_radius_m_);
    if (touching && !touching_) {
      if (collisions_ == 0) first_collision_ = {context.time_ns, pose};
      ++collisions_;
      omniflow::Scalar& count = collisions_out_.write();
      count.header = {context.time_ns, static_cast<std::uint32_t>(collisions_),
                      omniflow::Frame::kWorld};
      count.value = static_cast<double>(collisions_);
    }
    touching_ = touching;
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    if (collisions_ == 0) {
      fmt::print("robot_sim: no collisions\n");
    } else {
      fmt::print(
          "robot_sim: {} collision(s); the first at t = {:.3f} s, (x, z) = ({:.3f}, {:.3f}) m\n",
          collisions_, static_cast<double>(first_collision_.time_ns) * 1e-9,
          first_collision_.pose.x_m, first_collision_.pose.z_m);
    }
    return omniflow::Status::ok();
  }

 private:
  struct Contact {
    std::int64_t time_ns = 0;
    simulation::GroundPose pose;
  };

  /// Sample k of the sensor falls at the first tick at or after k / rate: the sensor keeps its
  /// own clock, and its samples land on the simulator's ticks.
  bool sensor_due(std::uint64_t release_index) const {
    const double t = static_cast<double>(release_index) * dt_s_;
    return static_cast<double>(pose_samples_) / pose_rate_hz_ <= t + 1e-12;
  }

  static void publish_pose(omniflow::PlanarPose& out, const simulation::GroundPose& pose,
                           std::int64_t time_ns, std::uint32_t sequence) {
    out.header = {time_ns, sequence, omniflow::Frame::kWorld};
    out.x_m = pose.x_m;
    out.z_m = pose.z_m;
    out.theta_rad = pose.theta_rad;
  }

  void load_map(const omniflow::OccupancyGrid& grid) {
    // Only on a new map (start-up, or a mapping update): the one place this node allocates.
    std::vector<bool> blocked(grid.cells.size());
    for (std::size_t i = 0; i < grid.cells.size(); ++i)
      blocked[i] = grid.cells[i] != omniflow::OccupancyGrid::kUnknown &&
                   grid.cells[i] >= omniflow::OccupancyGrid::kBlocked;
    collision_map_ = simulation::CollisionMap(
        static_cast<int>(grid.width_cells), static_cast<int>(grid.height_cells), grid.resolution_m,
        grid.origin_x_m, grid.origin_z_m, std::move(blocked));
  }

  std::optional<simulation::OmniRobotModel> model_;
  std::optional<simulation::PoseSensorModel> sensor_;
  simulation::CollisionMap collision_map_;
  std::int64_t period_ns_ = 0;
  double dt_s_ = 0.0;
  double pose_rate_hz_ = 60.0;
  double footprint_radius_m_ = 0.3;
  std::uint32_t pose_samples_ = 0;
  bool touching_ = false;
  std::uint64_t collisions_ = 0;
  Contact first_collision_;
  omniflow::Input<omniflow::WheelCommand> command_in_;
  omniflow::Input<omniflow::OccupancyGrid> grid_in_;
  omniflow::Output<omniflow::PlanarPose> true_pose_out_;
  omniflow::Output<omniflow::WheelSpeeds> wheels_out_;
  omniflow::Output<omniflow::PlanarPose> sensor_out_;
  omniflow::Output<omniflow::Scalar> collisions_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(RobotSim, "robot_sim", "0.1.0",
                "Simulated TOMR: motor lag, wheel slip, 1 kHz encoders, noisy pose sensor, "
                "collisions",
                kParams, kPorts)
