// Test fixture: publishes fixed wheel speed commands, and falls silent at a given time.
#include "omniflow/plugin.hpp"

namespace {
using omniflow::ParamType;

constexpr omniflow::ParamDecl kParams[] = {
    {"wheel1_rad_per_s", ParamType::kDouble, "rad/s", "0.0", -1e3, 1e3, nullptr, "Wheel 1"},
    {"wheel2_rad_per_s", ParamType::kDouble, "rad/s", "0.0", -1e3, 1e3, nullptr, "Wheel 2"},
    {"wheel3_rad_per_s", ParamType::kDouble, "rad/s", "0.0", -1e3, 1e3, nullptr, "Wheel 3"},
    {"silent_from_s", ParamType::kDouble, "s", "-1", -1, 1e9, nullptr,
     "From this time on (if >= 0), nothing is published"},
};
constexpr omniflow::PortDecl kPorts[] = {
    {"command", omniflow::PortDirection::kOutput, omniflow::WheelCommand::kTypeName, false,
     "The command"},
};

class WheelCommandSource final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    speeds_ = {p.get_double("wheel1_rad_per_s"), p.get_double("wheel2_rad_per_s"),
               p.get_double("wheel3_rad_per_s")};
    const double silent = p.get_double("silent_from_s");
    silent_from_ns_ = silent < 0 ? -1 : static_cast<std::int64_t>(silent * 1e9 + 0.5);
    output_ = context.output<omniflow::WheelCommand>("command");
    return omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    if (silent_from_ns_ >= 0 && context.time_ns >= silent_from_ns_) return omniflow::Status::ok();
    auto& command = output_.write();
    command.header = {context.time_ns, static_cast<std::uint32_t>(context.release_index),
                      omniflow::Frame::kRobot};
    command.wheel_rad_per_s = speeds_;
    return omniflow::Status::ok();
  }

 private:
  std::array<double, 3> speeds_{};
  std::int64_t silent_from_ns_ = -1;
  omniflow::Output<omniflow::WheelCommand> output_;
};
}  // namespace

OMNIFLOW_PLUGIN(WheelCommandSource, "wheel_command_source", "1.0.0",
                "Test fixture: fixed wheel commands", std::span<const omniflow::ParamDecl>(kParams),
                kPorts)
