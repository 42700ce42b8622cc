// The omni_drive node: the controller's wheel commands to the drives over CAN, the drives'
// measured wheel speeds back to the graph, and the host's watchdogs (README.md).
#include <fmt/format.h>

#include <memory>
#include <optional>
#include <string>

#include "drive_link.hpp"
#include "drive_supervisor.hpp"
#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/drivers/can_port.hpp"
#include "omniflow/drivers/drive_params.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace drive = omniflow::drive;
namespace drivers = omniflow::drivers;
using drivers::kDriveBusParams;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"command_timeout_s", ParamType::kDouble, "s", "0.05", 0.001, 10.0, nullptr,
     "No fresh wheel command for this long: wheels to zero (more than the controller's period)"},
    {"feedback_timeout_s", ParamType::kDouble, "s", "0.005", 0.001, 10.0, nullptr,
     "A wheel's feedback older than this: safe stop of all three (at least one period)"},
    {"heartbeat_timeout_s", ParamType::kDouble, "s", "0.05", 0.02, 10.0, nullptr,
     "The board's status or a drive's heartbeat (every 10 ms) older than this: safe stop"},
    {"startup_timeout_s", ParamType::kDouble, "s", "2.0", 0.0, 60.0, nullptr,
     "Drives not enabled and reporting by then: safe stop"},
    {"recovery_time_s", ParamType::kDouble, "s", "0.1", 0.0, 60.0, nullptr,
     "After a fault, all must be well this long before the wheels drive again"},
    {"status_rate_hz", ParamType::kDouble, "Hz", "10", 0.1, 1e4, nullptr,
     "DriveStatus rate (and at every change of state or faults)"},
};

constexpr auto kParams = omniflow::join_params(kDriveBusParams, kOwnParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"command", PortDirection::kInput, omniflow::WheelCommand::kTypeName, false,
     "Wheel speed commands, wheels numbered as eq. 6"},
    {"rx", PortDirection::kInput, omniflow::CanFrames::kTypeName, false,
     "Frames from the drives (bus: virtual)"},
    {"tx", PortDirection::kOutput, omniflow::CanFrames::kTypeName, false,
     "Frames sent this tick (the virtual bus, or a copy of what went to SocketCAN)"},
    {"wheel_speeds", PortDirection::kOutput, omniflow::WheelSpeeds::kTypeName, false,
     "Measured wheel speeds, robot frame, when all three wheels reported"},
    {"status", PortDirection::kOutput, omniflow::DriveStatus::kTypeName, false,
     "State, faults and frame counts of the link to the drives"},
};

std::int64_t seconds_to_ns(double seconds) {
  return static_cast<std::int64_t>(std::llround(seconds * 1e9));
}

class OmniDrive final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (context.period_ns() <= 0) {
      return omniflow::Status::error(
          "omni_drive sends setpoints at the control rate: give it rate_hz (1000 on the "
          "prototype)");
    }
    period_ns_ = context.period_ns();
    drive::SupervisorParameters supervision;
    supervision.command_timeout_ns = seconds_to_ns(p.get_double("command_timeout_s"));
    supervision.feedback_timeout_ns = seconds_to_ns(p.get_double("feedback_timeout_s"));
    supervision.heartbeat_timeout_ns = seconds_to_ns(p.get_double("heartbeat_timeout_s"));
    supervision.startup_timeout_ns = seconds_to_ns(p.get_double("startup_timeout_s"));
    supervision.recovery_time_ns = seconds_to_ns(p.get_double("recovery_time_s"));
    if (supervision.feedback_timeout_ns < period_ns_) {
      return omniflow::Status::error(fmt::format(
          "feedback_timeout_s = {} s is shorter than the node's period ({} s): every tick would "
          "be a fault",
          p.get_double("feedback_timeout_s"), static_cast<double>(period_ns_) * 1e-9));
    }
    supervisor_.emplace(supervision);
    protocol_ = p.get_string("protocol");
    if (protocol_ == "stm32") {
      link_ = drive::make_stm32_link();
    } else {
      drive::Cia402LinkParameters cia402;
      cia402.first_node_id = static_cast<std::uint8_t>(p.get_int("first_node_id"));
      cia402.host_node_id = static_cast<std::uint8_t>(p.get_int("host_node_id"));
      cia402.velocity_units_per_rad_per_s = p.get_double("velocity_units_per_rad_per_s");
      for (int w = 0; w < drive::kWheels; ++w) {
        if (cia402.first_node_id + w == cia402.host_node_id) {
          return omniflow::Status::error(fmt::format(
              "host_node_id = {} is also the node id of wheel {}", cia402.host_node_id, w + 1));
        }
      }
      link_ = drive::make_cia402_link(cia402);
    }
    bus_ = drivers::CanEndpoint(p.get_string("bus"));
    status_period_ns_ = seconds_to_ns(1.0 / p.get_double("status_rate_hz"));
    command_in_ = context.input<omniflow::WheelCommand>("command");
    rx_in_ = context.input<omniflow::CanFrames>("rx");
    tx_out_ = context.output<omniflow::CanFrames>("tx");
    wheels_out_ = context.output<omniflow::WheelSpeeds>("wheel_speeds");
    status_out_ = context.output<omniflow::DriveStatus>("status");
    return omniflow::Status::ok();
  }

  omniflow::Status start() override {
    const drivers::CanResult opened = bus_.open();
    return opened.ok ? omniflow::Status::ok() : omniflow::Status::error(opened.error);
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const std::int64_t now = context.time_ns;
    receive(now);
    if (command_in_.fresh() && command_in_.get() != nullptr) {
      setpoint_ = command_in_.get()->wheel_rad_per_s;
      last_command_ns_ = now;
    }
    drive::BusCondition bus;
    bus.send_failed = last_send_failed_;
    bus.bus_off = bus_off_;
    bus.error_passive = error_passive_until_ns_ > now;
    supervisor_->update(now, last_command_ns_, link_->observation(), bus);

    bus_.begin_tick(tx_out_.write(), now, static_cast<std::uint32_t>(context.release_index));
    link_->send_cycle(now, setpoint_, supervisor_->hold_zero(), bus_);
    last_send_failed_ = bus_.tick_failed();
    last_tick_ns_ = now;

    publish_wheel_speeds(now);
    publish_status(now);
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    // The drives stop on their own heartbeat timeout, but a clean exit says so at once.
    bus_.end_ticks();
    if (!bus_.is_virtual()) link_->send_cycle(last_tick_ns_, {}, true, bus_);
    const auto& o = link_->observation();
    fmt::print(
        "omni_drive ({}, {}): {} frames sent ({} refused by the bus), {} received, {} malformed "
        "(ignored), {} safe stop(s), {} recover(ies), faults seen: {}\n",
        protocol_, bus_.name(), bus_.sent(), bus_.send_failures(), bus_.received(),
        o.frames_malformed, supervisor_->safe_stops(), supervisor_->recoveries(),
        omniflow::drive_fault_names(supervisor_->faults_seen()));
    bus_.close();
    return omniflow::Status::ok();
  }

 private:
  void apply_errors(const drivers::CanBusErrors& errors, std::int64_t now) {
    if (errors.bus_off) bus_off_ = true;
    if (errors.controller_restarted) bus_off_ = false;
    // Controllers report entering error passive, and leaving it only on newer kernels: a
    // report holds for five periods after the last one.
    if (errors.error_passive) error_passive_until_ns_ = now + 5 * period_ns_;
  }

  void receive(std::int64_t now) {
    bool received_any = false;
    apply_errors(bus_.receive(rx_in_,
                              [&](const drivers::CanFrame& frame) {
                                received_any = true;
                                link_->receive(frame, now);
                              }),
                 now);
    // A controller that is bus-off receives nothing: a frame means it is back.
    if (received_any) bus_off_ = false;
  }

  void publish_wheel_speeds(std::int64_t now) {
    const auto& o = link_->observation();
    if (!(o.fresh[0] && o.fresh[1] && o.fresh[2])) return;
    omniflow::WheelSpeeds& wheels = wheels_out_.write();
    wheels.header = {now, wheel_samples_++, omniflow::Frame::kRobot};
    wheels.wheel_rad_per_s = o.speed_rad_per_s;
    link_->clear_fresh();
  }

  void publish_status(std::int64_t now) {
    const auto state = supervisor_->state();
    const auto faults = supervisor_->faults();
    const bool changed = state != last_state_ || faults != last_faults_;
    if (!changed && last_status_ns_ >= 0 && now - last_status_ns_ < status_period_ns_) return;
    last_state_ = state;
    last_faults_ = faults;
    last_status_ns_ = now;
    const auto& o = link_->observation();
    omniflow::DriveStatus& status = status_out_.write();
    status.header = {now, status_samples_++, omniflow::Frame::kRobot};
    status.state = state;
    status.fault_flags = faults;
    status.fault_flags_seen = supervisor_->faults_seen();
    status.wheel_faults = o.wheel_faults;
    status.frames_sent = bus_.sent();
    status.frames_received = bus_.received();
    status.frames_malformed = o.frames_malformed;
    status.safe_stops = supervisor_->safe_stops();
    status.recoveries = supervisor_->recoveries();
  }

  std::string protocol_;
  drivers::CanEndpoint bus_;
  std::unique_ptr<drive::DriveLink> link_;
  std::optional<drive::DriveSupervisor> supervisor_;
  drive::WheelSpeedArray setpoint_{};
  std::int64_t period_ns_ = 0;
  std::int64_t last_command_ns_ = -1;
  std::int64_t status_period_ns_ = 0;
  std::int64_t last_status_ns_ = -1;
  std::int64_t error_passive_until_ns_ = -1;
  bool bus_off_ = false;
  std::int64_t last_tick_ns_ = 0;
  bool last_send_failed_ = false;
  std::uint32_t wheel_samples_ = 0;
  std::uint32_t status_samples_ = 0;
  omniflow::DriveLinkState last_state_ = omniflow::DriveLinkState::kStarting;
  std::uint32_t last_faults_ = ~0U;
  omniflow::Input<omniflow::WheelCommand> command_in_;
  omniflow::Input<omniflow::CanFrames> rx_in_;
  omniflow::Output<omniflow::CanFrames> tx_out_;
  omniflow::Output<omniflow::WheelSpeeds> wheels_out_;
  omniflow::Output<omniflow::DriveStatus> status_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(OmniDrive, "omni_drive", "0.1.0",
                "Wheel drives over CAN (STM32 board or CiA 402; virtual bus or SocketCAN) with "
                "watchdogs and automatic recovery",
                kParams, kPorts)
