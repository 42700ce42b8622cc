// The drive_board_sim node: the drives' end of the CAN bus, simulated, with faults to inject
// (README.md). Its motor commands drive robot_sim; robot_sim's encoders come back as feedback.
#include <fmt/format.h>

#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "board_model.hpp"
#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/drivers/can_port.hpp"
#include "omniflow/drivers/drive_params.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace board = omniflow::drive_board;
namespace drivers = omniflow::drivers;
using drivers::kDriveBusParams;

constexpr std::size_t kMaxFramesPerTick = drivers::CanEndpoint::kMaxFramesPerTick;
constexpr int kMaxDelayTicks = 1000;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"watchdog_timeout_s", ParamType::kDouble, "s", "0.05", 0.02, 10.0, nullptr,
     "No setpoint or host heartbeat (every 10 ms) for this long: motors to zero, watchdog "
     "fault"},
    {"status_period_s", ParamType::kDouble, "s", "0.01", 0.001, 10.0, nullptr,
     "Board status (STM32) or heartbeat (CiA 402) period"},
    {"encoder_counts_per_rev", ParamType::kInt, "", "65536", 1, 1e9, nullptr,
     "Encoder counts per wheel turn, in the feedback's position"},
    {"supply_voltage_v", ParamType::kDouble, "V", "24.0", 0.0, 25.5, nullptr,
     "Reported supply voltage (STM32 status)"},
    {"die_at_s", ParamType::kDouble, "s", "-1", -1.0, 1e9, nullptr,
     "Fault: the board dies (silent, motors unpowered) from this time; -1: never"},
    {"mute_at_s", ParamType::kDouble, "s", "-1", -1.0, 1e9, nullptr,
     "Fault: the board's frames are lost from this time (it still drives); -1: never"},
    {"mute_for_s", ParamType::kDouble, "s", "0.1", 0.0, 1e9, nullptr, "How long frames are lost"},
    {"bus_off_at_s", ParamType::kDouble, "s", "-1", -1.0, 1e9, nullptr,
     "Fault: the bus goes off (nothing passes, error frames to the host); -1: never"},
    {"bus_off_for_s", ParamType::kDouble, "s", "0.2", 0.0, 1e9, nullptr,
     "How long until the controller restarts"},
    {"error_passive_at_s", ParamType::kDouble, "s", "-1", -1.0, 1e9, nullptr,
     "Fault: an error frame reports the controller error passive at this time; -1: never"},
    {"stall_wheel", ParamType::kInt, "", "0", 0, 3, nullptr,
     "Fault: this wheel's motor is blocked from stall_at_s; 0: none"},
    {"stall_at_s", ParamType::kDouble, "s", "-1", -1.0, 1e9, nullptr, "When the motor blocks"},
    {"delay_ticks", ParamType::kInt, "", "0", 0, kMaxDelayTicks, nullptr,
     "Fault: the board's frames reach the bus this many ticks late"},
    {"drop_probability", ParamType::kDouble, "", "0", 0.0, 1.0, nullptr,
     "Fault: each of the board's frames is lost with this probability (seeded)"},
    {"corrupt_probability", ParamType::kDouble, "", "0", 0.0, 1.0, nullptr,
     "Fault: each of the board's frames loses its last byte with this probability (seeded): "
     "a malformed frame"},
};

constexpr auto kParams = omniflow::join_params(kDriveBusParams, kOwnParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"rx", PortDirection::kInput, omniflow::CanFrames::kTypeName, false,
     "Frames from the host (bus: virtual)"},
    {"encoders", PortDirection::kInput, omniflow::WheelSpeeds::kTypeName, false,
     "The wheels' measured speeds (robot_sim); unconnected: ideal motors"},
    {"tx", PortDirection::kOutput, omniflow::CanFrames::kTypeName, false,
     "Frames the board put on the bus this tick (the virtual bus)"},
    {"motor_command", PortDirection::kOutput, omniflow::WheelCommand::kTypeName, false,
     "What the motors are driven to, every tick (robot_sim's command)"},
};

std::int64_t seconds_to_ns(double seconds) {
  return seconds < 0.0 ? -1 : static_cast<std::int64_t>(std::llround(seconds * 1e9));
}

bool within(std::int64_t now, std::int64_t start, std::int64_t length) {
  return start >= 0 && now >= start && now < start + length;
}

/// Frames of one tick, kept for delay_ticks before they reach the bus.
class DelayLine final {
 public:
  void configure(int delay_ticks) {
    slots_.assign(static_cast<std::size_t>(delay_ticks) + 1, {});
    for (auto& slot : slots_)
      slot.reserve(kMaxFramesPerTick);
  }
  std::vector<drivers::CanFrame>& entering(std::uint64_t tick) {
    auto& slot = slots_[tick % slots_.size()];
    slot.clear();
    return slot;
  }
  /// The frames that entered delay_ticks ago (the same slot, before it is reused).
  std::vector<drivers::CanFrame>& leaving(std::uint64_t tick) {
    return slots_[(tick + 1) % slots_.size()];
  }

 private:
  std::vector<std::vector<drivers::CanFrame>> slots_;
};

class CollectSink final : public board::BoardFrameSink {
 public:
  explicit CollectSink(std::vector<drivers::CanFrame>& out, std::int64_t now_ns)
      : out_(out), now_ns_(now_ns) {}
  void send(const drivers::CanFrame& frame) override {
    if (out_.size() >= kMaxFramesPerTick) return;
    out_.push_back(frame);
    out_.back().timestamp_ns = now_ns_;
  }

 private:
  std::vector<drivers::CanFrame>& out_;
  std::int64_t now_ns_;
};

class DriveBoardSim final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (context.period_ns() <= 0)
      return omniflow::Status::error("drive_board_sim runs at a fixed rate: give it rate_hz");
    dt_s_ = static_cast<double>(context.period_ns()) * 1e-9;
    board::BoardParameters parameters;
    parameters.watchdog_timeout_ns = seconds_to_ns(p.get_double("watchdog_timeout_s"));
    parameters.status_period_ns = seconds_to_ns(p.get_double("status_period_s"));
    parameters.encoder_counts_per_rev = static_cast<double>(p.get_int("encoder_counts_per_rev"));
    parameters.supply_voltage_v = p.get_double("supply_voltage_v");
    parameters.first_node_id = static_cast<std::uint8_t>(p.get_int("first_node_id"));
    parameters.host_node_id = static_cast<std::uint8_t>(p.get_int("host_node_id"));
    parameters.velocity_units_per_rad_per_s = p.get_double("velocity_units_per_rad_per_s");
    protocol_ = p.get_string("protocol");
    board_ = protocol_ == "stm32" ? board::make_stm32_board(parameters)
                                  : board::make_cia402_drives(parameters);
    bus_ = drivers::CanEndpoint(p.get_string("bus"));
    die_at_ns_ = seconds_to_ns(p.get_double("die_at_s"));
    mute_at_ns_ = seconds_to_ns(p.get_double("mute_at_s"));
    mute_for_ns_ = seconds_to_ns(p.get_double("mute_for_s"));
    bus_off_at_ns_ = seconds_to_ns(p.get_double("bus_off_at_s"));
    bus_off_for_ns_ = seconds_to_ns(p.get_double("bus_off_for_s"));
    stall_wheel_ = static_cast<int>(p.get_int("stall_wheel"));
    stall_at_ns_ = seconds_to_ns(p.get_double("stall_at_s"));
    if (stall_wheel_ != 0 && stall_at_ns_ < 0)
      return omniflow::Status::error("stall_wheel is set but stall_at_s is not: give both");
    drop_probability_ = p.get_double("drop_probability");
    corrupt_probability_ = p.get_double("corrupt_probability");
    error_passive_at_ns_ = seconds_to_ns(p.get_double("error_passive_at_s"));
    random_.seed(context.seed());
    delay_.configure(static_cast<int>(p.get_int("delay_ticks")));
    rx_in_ = context.input<omniflow::CanFrames>("rx");
    encoders_in_ = context.input<omniflow::WheelSpeeds>("encoders");
    tx_out_ = context.output<omniflow::CanFrames>("tx");
    motor_out_ = context.output<omniflow::WheelCommand>("motor_command");
    return omniflow::Status::ok();
  }

  omniflow::Status start() override {
    const drivers::CanResult opened = bus_.open();
    return opened.ok ? omniflow::Status::ok() : omniflow::Status::error(opened.error);
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const std::int64_t now = context.time_ns;
    const bool dead = die_at_ns_ >= 0 && now >= die_at_ns_;
    const bool bus_off = within(now, bus_off_at_ns_, bus_off_for_ns_);
    bus_.begin_tick(tx_out_.write(), now, static_cast<std::uint32_t>(context.release_index));
    if (!dead && !bus_off) {
      // The board's controller reports its own errors to no one: they are the host's to see.
      (void)bus_.receive(rx_in_,
                         [&](const drivers::CanFrame& frame) { board_->receive(frame, now); });
    } else {
      bus_.skip(rx_in_);
    }
    // Motors: the board's command, a blocked motor held at zero; encoders: robot_sim's, or
    // ideal motors when nothing measures them.
    board::WheelSpeedArray command = dead ? board::WheelSpeedArray{} : board_->motor_command();
    if (stall_wheel_ != 0 && now >= stall_at_ns_)
      command[static_cast<std::size_t>(stall_wheel_ - 1)] = 0.0;
    board::WheelSpeedArray measured = command;
    if (encoders_in_.get() != nullptr) measured = encoders_in_.get()->wheel_rad_per_s;

    auto& produced = delay_.entering(context.release_index);
    if (!dead) {
      CollectSink sink(produced, now);
      board_->step(now, measured, dt_s_, sink);
    }
    // The bus: what the board produced delay_ticks ago, unless lost.
    const bool muted = within(now, mute_at_ns_, mute_for_ns_);
    if (bus_off_at_ns_ >= 0 && now == first_tick_at_or_after(bus_off_at_ns_, context))
      bus_.send_error({.bus_off = true});
    if (bus_off_at_ns_ >= 0 &&
        now == first_tick_at_or_after(bus_off_at_ns_ + bus_off_for_ns_, context))
      bus_.send_error({.controller_restarted = true});
    if (error_passive_at_ns_ >= 0 && now == first_tick_at_or_after(error_passive_at_ns_, context))
      bus_.send_error({.error_passive = true});
    for (drivers::CanFrame& frame : delay_.leaving(context.release_index)) {
      if (dead || bus_off || muted || chance(drop_probability_)) continue;
      if (frame.length > 0 && chance(corrupt_probability_)) --frame.length;
      bus_.send(frame);
    }

    omniflow::WheelCommand& motors = motor_out_.write();
    motors.header = {now, static_cast<std::uint32_t>(context.release_index),
                     omniflow::Frame::kRobot};
    motors.wheel_rad_per_s = command;
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    fmt::print(
        "drive_board_sim ({}, {}): {} frames sent, {} received, {} malformed (ignored), {} "
        "ticks' frames missed, board {}\n",
        protocol_, bus_.name(), bus_.sent(), bus_.received(), board_->frames_malformed(),
        bus_.missed_ticks(), board_->faulted() ? "in fault" : "not in fault");
    bus_.close();
    return omniflow::Status::ok();
  }

 private:
  static std::int64_t first_tick_at_or_after(std::int64_t time_ns,
                                             const omniflow::TickContext& context) {
    const std::int64_t period = context.period_ns;
    return (time_ns + period - 1) / period * period;
  }

  bool chance(double probability) {
    if (probability <= 0.0) return false;
    constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
    return static_cast<double>(random_() >> 11) * kScale < probability;
  }

  std::string protocol_;
  drivers::CanEndpoint bus_;
  std::unique_ptr<board::DriveBoard> board_;
  DelayLine delay_;
  std::mt19937_64 random_;
  double dt_s_ = 0.001;
  double drop_probability_ = 0.0;
  double corrupt_probability_ = 0.0;
  std::int64_t error_passive_at_ns_ = -1;
  std::int64_t die_at_ns_ = -1;
  std::int64_t mute_at_ns_ = -1;
  std::int64_t mute_for_ns_ = 0;
  std::int64_t bus_off_at_ns_ = -1;
  std::int64_t bus_off_for_ns_ = 0;
  std::int64_t stall_at_ns_ = -1;
  int stall_wheel_ = 0;
  omniflow::Input<omniflow::CanFrames> rx_in_;
  omniflow::Input<omniflow::WheelSpeeds> encoders_in_;
  omniflow::Output<omniflow::CanFrames> tx_out_;
  omniflow::Output<omniflow::WheelCommand> motor_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(DriveBoardSim, "drive_board_sim", "0.1.0",
                "Simulated drives on CAN (STM32 board or CiA 402; virtual bus or SocketCAN): "
                "watchdogs, encoders, fault injection",
                kParams, kPorts)
