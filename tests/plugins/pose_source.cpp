// Test fixture: publishes a fixed planar pose in the world frame.
#include "omniflow/plugin.hpp"

namespace {
using omniflow::ParamType;

constexpr omniflow::ParamDecl kParams[] = {
    {"x_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "x"},
    {"z_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "z"},
    {"theta_rad", ParamType::kDouble, "rad", "0.0", -10, 10, nullptr, "heading"},
    {"jump_at_s", ParamType::kDouble, "s", "-1", -1, 1e9, nullptr,
     "From this time on (if >= 0), x is offset by jump_x_m"},
    {"jump_x_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "Size of the jump in x"},
    {"omega_rad_per_s", ParamType::kDouble, "rad/s", "0.0", -100, 100, nullptr,
     "Turn rate: theta grows by this much per second"},
    {"stamp_delay_s", ParamType::kDouble, "s", "0.0", 0, 10, nullptr,
     "Each pose published describes (and is stamped with) this long ago, as a camera's does"},
};
constexpr omniflow::PortDecl kPorts[] = {
    {"pose", omniflow::PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false, "The pose"},
};

class PoseSource final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    pose_ = {{0, 0, omniflow::Frame::kWorld},
             p.get_double("x_m"),
             p.get_double("z_m"),
             p.get_double("theta_rad")};
    jump_at_ns_ = static_cast<std::int64_t>(p.get_double("jump_at_s") * 1e9);
    jump_x_m_ = p.get_double("jump_x_m");
    omega_rad_per_s_ = p.get_double("omega_rad_per_s");
    delay_ns_ = static_cast<std::int64_t>(p.get_double("stamp_delay_s") * 1e9);
    output_ = context.output<omniflow::PlanarPose>("pose");
    return omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    const std::int64_t seen_ns = context.time_ns - delay_ns_;
    if (seen_ns < 0) return omniflow::Status::ok();  // nothing seen yet
    auto& pose = output_.write();
    pose = pose_;
    pose.header.stamp_ns = seen_ns;
    if (jump_at_ns_ >= 0 && seen_ns >= jump_at_ns_) pose.x_m += jump_x_m_;
    pose.theta_rad += omega_rad_per_s_ * static_cast<double>(seen_ns) * 1e-9;
    return omniflow::Status::ok();
  }

 private:
  omniflow::PlanarPose pose_;
  std::int64_t jump_at_ns_ = -1;
  double jump_x_m_ = 0.0;
  double omega_rad_per_s_ = 0.0;
  std::int64_t delay_ns_ = 0;
  omniflow::Output<omniflow::PlanarPose> output_;
};
}  // namespace

OMNIFLOW_PLUGIN(PoseSource, "pose_source", "1.0.0", "Test fixture: a fixed planar pose",
                std::span<const omniflow::ParamDecl>(kParams), kPorts)
