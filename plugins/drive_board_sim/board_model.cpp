#include "board_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <variant>

#include "omniflow/drivers/can_payload.hpp"
#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace omniflow::drive_board {

namespace {

using drivers::CanFrame;

bool due(std::int64_t& last_ns, std::int64_t now_ns, std::int64_t period_ns) {
  if (last_ns >= 0 && now_ns - last_ns < period_ns) return false;
  last_ns = now_ns;
  return true;
}

bool older_than(std::int64_t last_ns, std::int64_t now_ns, std::int64_t timeout_ns) {
  return last_ns >= 0 && now_ns - last_ns > timeout_ns;
}

/// A motor that does not turn although driven: the same rule for both boards.
class StallDetector final {
 public:
  /// True once the stall has lasted `parameters.stall_time_ns`.
  bool update(double setpoint, double measured, std::int64_t now_ns, const BoardParameters& p) {
    if (std::abs(setpoint) < p.stall_setpoint_rad_per_s ||
        std::abs(measured) > p.stall_speed_rad_per_s) {
      since_ns_ = -1;
      return false;
    }
    if (since_ns_ < 0) since_ns_ = now_ns;
    return now_ns - since_ns_ >= p.stall_time_ns;
  }
  void reset() { since_ns_ = -1; }

 private:
  std::int64_t since_ns_ = -1;
};

/// Encoder counts, integrated from the wheel's speed; int32 on the wire, so it wraps.
class Encoder final {
 public:
  void advance(double speed_rad_per_s, double dt_s, double counts_per_rev) {
    counts_ += speed_rad_per_s * dt_s * counts_per_rev / (2.0 * std::numbers::pi);
    // Keep the accumulator small: the wire value wraps at 2^32 anyway.
    constexpr double kWrap = 4294967296.0;
    counts_ = std::fmod(counts_, kWrap);
  }
  std::int32_t wire_counts() const {
    const auto whole = static_cast<std::int64_t>(std::floor(counts_));
    return static_cast<std::int32_t>(static_cast<std::uint32_t>(whole & 0xFFFFFFFF));
  }

 private:
  double counts_ = 0.0;
};

class Stm32Board final : public DriveBoard {
 public:
  explicit Stm32Board(const BoardParameters& parameters) : parameters_(parameters) {}

  void receive(const CanFrame& frame, std::int64_t now_ns) override {
    namespace stm32 = drivers::stm32;
    const stm32::Decoded decoded = stm32::decode(frame);
    if (!decoded.message) {
      if (decoded.error != stm32::DecodeError::kUnknownId) ++frames_malformed_;
      return;
    }
    if (const auto* enable = std::get_if<stm32::Enable>(&*decoded.message)) {
      switch (enable->command) {
        case stm32::EnableCommand::kDisable:
          if (state_ != stm32::BoardState::kFault) state_ = stm32::BoardState::kDisabled;
          setpoints_ = {};
          break;
        case stm32::EnableCommand::kEnable:
          if (state_ == stm32::BoardState::kDisabled) {
            state_ = stm32::BoardState::kEnabled;
            // The watchdog runs from the moment the board is enabled.
            last_setpoint_ns_ = std::max(last_setpoint_ns_, now_ns);
            last_heartbeat_ns_ = std::max(last_heartbeat_ns_, now_ns);
          }
          break;
        case stm32::EnableCommand::kResetFaults:
          faults_ = {};
          for (auto& stall : stalls_)
            stall.reset();
          if (state_ == stm32::BoardState::kFault) state_ = stm32::BoardState::kDisabled;
          break;
      }
    } else if (std::holds_alternative<stm32::HostHeartbeat>(*decoded.message)) {
      last_heartbeat_ns_ = now_ns;
    } else if (const auto* setpoint = std::get_if<stm32::Setpoint>(&*decoded.message)) {
      last_setpoint_ns_ = now_ns;
      if (state_ == stm32::BoardState::kEnabled)
        setpoints_[static_cast<std::size_t>(setpoint->wheel - 1)] = setpoint->speed_rad_per_s;
    }
  }

  void step(std::int64_t now_ns, const WheelSpeedArray& measured, double dt_s,
            BoardFrameSink& sink) override {
    namespace stm32 = drivers::stm32;
    if (state_ == stm32::BoardState::kEnabled) {
      if (older_than(last_setpoint_ns_, now_ns, parameters_.watchdog_timeout_ns) ||
          older_than(last_heartbeat_ns_, now_ns, parameters_.watchdog_timeout_ns)) {
        for (auto& fault : faults_)
          fault |= stm32::kWatchdog;
        enter_fault();
      }
      for (std::size_t w = 0; w < kWheels; ++w) {
        if (state_ == stm32::BoardState::kEnabled &&
            stalls_[w].update(setpoints_[w], measured[w], now_ns, parameters_)) {
          faults_[w] |= stm32::kStall;
          enter_fault();
        }
      }
    }
    for (int w = 1; w <= kWheels; ++w) {
      const auto i = static_cast<std::size_t>(w - 1);
      encoders_[i].advance(measured[i], dt_s, parameters_.encoder_counts_per_rev);
      constexpr double kLimit = 327.67;  // int16 of 0.01 rad/s
      send(stm32::Feedback{w, encoders_[i].wire_counts(), std::clamp(measured[i], -kLimit, kLimit),
                           feedback_counter_},
           sink);
    }
    ++feedback_counter_;
    if (due(last_status_ns_, now_ns, parameters_.status_period_ns)) {
      stm32::BoardStatus status;
      status.state = state_;
      status.counter = status_counter_++;
      for (std::size_t w = 0; w < kWheels; ++w)
        status.faults[w] = faults_[w];
      status.supply_voltage_v = parameters_.supply_voltage_v;
      send(status, sink);
    }
  }

  WheelSpeedArray motor_command() const override {
    return state_ == drivers::stm32::BoardState::kEnabled ? setpoints_ : WheelSpeedArray{};
  }
  bool faulted() const override { return state_ == drivers::stm32::BoardState::kFault; }

 private:
  void enter_fault() {
    state_ = drivers::stm32::BoardState::kFault;
    setpoints_ = {};
  }
  static void send(const drivers::stm32::Message& message, BoardFrameSink& sink) {
    if (const auto frame = drivers::stm32::encode(message)) sink.send(*frame);
  }

  BoardParameters parameters_;
  drivers::stm32::BoardState state_ = drivers::stm32::BoardState::kDisabled;
  WheelSpeedArray setpoints_{};
  std::array<std::uint8_t, kWheels> faults_{};
  std::array<StallDetector, kWheels> stalls_{};
  std::array<Encoder, kWheels> encoders_{};
  std::int64_t last_setpoint_ns_ = -1;
  std::int64_t last_heartbeat_ns_ = -1;
  std::int64_t last_status_ns_ = -1;
  std::uint8_t feedback_counter_ = 0;
  std::uint8_t status_counter_ = 0;
};

class Cia402Drives final : public DriveBoard {
 public:
  explicit Cia402Drives(const BoardParameters& parameters) : parameters_(parameters) {}

  void receive(const CanFrame& frame, std::int64_t now_ns) override {
    namespace cia402 = drivers::cia402;
    if (frame.extended) return;
    if (frame.id == cia402::kNmtId) return receive_nmt(frame);
    if (frame.id == cia402::kSyncId) {
      if (frame.length != 0) return malformed();
      for (Drive& drive : drives_)
        drive.sync_pending = drive.nmt == cia402::NmtState::kOperational;
      return;
    }
    if (frame.id == cia402::kHeartbeatBase + parameters_.host_node_id) {
      if (cia402::decode_heartbeat(frame, parameters_.host_node_id).value) {
        last_host_heartbeat_ns_ = now_ns;
      } else {
        malformed();
      }
      return;
    }
    for (std::size_t w = 0; w < kWheels; ++w) {
      const auto node = node_of(w);
      Drive& drive = drives_[w];
      if (frame.id == cia402::kRpdo1Base + node) {
        const auto command = cia402::decode_rpdo1(frame, node);
        if (!command.value) return malformed();
        if (drive.nmt != cia402::NmtState::kOperational) return;  // PDOs only when operational
        drive.last_rpdo_ns = now_ns;
        apply_controlword(drive, command.value->controlword);
        drive.target_velocity = command.value->target_velocity;
        return;
      }
      if (frame.id == cia402::kSdoRequestBase + node) return receive_sdo(drive, node, frame);
    }
  }

  void step(std::int64_t now_ns, const WheelSpeedArray& measured, double /*dt_s*/,
            BoardFrameSink& sink) override {
    namespace cia402 = drivers::cia402;
    const bool heartbeat_due = due(last_heartbeat_ns_, now_ns, parameters_.status_period_ns);
    // SDO answers go out in the cycle after the request, as a drive's would.
    for (auto& answer : pending_sdo_answers_) {
      if (answer) sink.send(*answer);
      answer.reset();
    }
    for (std::size_t w = 0; w < kWheels; ++w) {
      const auto node = node_of(w);
      Drive& drive = drives_[w];
      if (!drive.booted) {
        // Boot-up message, then pre-operational (CiA 301): the host configures from here.
        send(cia402::encode_heartbeat(node, cia402::NmtState::kBootUp), sink);
        drive.booted = true;
        drive.nmt = cia402::NmtState::kPreOperational;
        drive.state = cia402::DriveState::kSwitchOnDisabled;
        continue;
      }
      if (drive.nmt == cia402::NmtState::kOperational) {
        // Heartbeat consumer and RPDO timeout: the host fell silent.
        if (older_than(last_host_heartbeat_ns_, now_ns, parameters_.watchdog_timeout_ns))
          fault(drive, node, 0x8130, sink);  // life guard / heartbeat error
        else if (drive.state == cia402::DriveState::kOperationEnabled &&
                 older_than(drive.last_rpdo_ns, now_ns, parameters_.watchdog_timeout_ns))
          fault(drive, node, 0x8250, sink);  // RPDO timeout
        else if (drive.state == cia402::DriveState::kOperationEnabled &&
                 drive.stall.update(speed_of(drive), measured[w], now_ns, parameters_))
          fault(drive, node, 0x7121, sink);  // motor blocked
      }
      if (drive.pending_error_reset) {
        send(cia402::encode_emergency(node, {0x0000, 0x00}), sink);
        drive.pending_error_reset = false;
      }
      if (drive.sync_pending) {
        const double units = std::clamp(measured[w] * parameters_.velocity_units_per_rad_per_s,
                                        -2147483647.0, 2147483647.0);
        send(cia402::encode_tpdo1(node, {cia402::statusword_of(drive.state),
                                         static_cast<std::int32_t>(std::lround(units))}),
             sink);
        drive.sync_pending = false;
      }
      if (heartbeat_due) send(cia402::encode_heartbeat(node, drive.nmt), sink);
    }
  }

  WheelSpeedArray motor_command() const override {
    WheelSpeedArray command{};
    for (std::size_t w = 0; w < kWheels; ++w)
      command[w] = speed_of(drives_[w]);
    return command;
  }
  bool faulted() const override {
    return std::any_of(drives_.begin(), drives_.end(), [](const Drive& d) {
      return d.state == drivers::cia402::DriveState::kFault;
    });
  }

 private:
  struct Drive final {
    bool booted = false;
    drivers::cia402::NmtState nmt = drivers::cia402::NmtState::kBootUp;
    drivers::cia402::DriveState state = drivers::cia402::DriveState::kNotReadyToSwitchOn;
    std::int8_t mode = 0;
    std::uint16_t last_controlword = 0;
    std::uint16_t error_code = 0;  ///< 0x603F
    std::int32_t target_velocity = 0;
    std::int64_t last_rpdo_ns = -1;
    bool sync_pending = false;
    bool pending_error_reset = false;
    StallDetector stall;
  };

  std::uint8_t node_of(std::size_t wheel) const {
    return static_cast<std::uint8_t>(parameters_.first_node_id + wheel);
  }

  double speed_of(const Drive& drive) const {
    const bool driving = drive.nmt == drivers::cia402::NmtState::kOperational &&
                         drive.state == drivers::cia402::DriveState::kOperationEnabled &&
                         drive.mode == drivers::cia402::kProfileVelocityMode;
    return driving ? drive.target_velocity / parameters_.velocity_units_per_rad_per_s : 0.0;
  }

  void malformed() { ++frames_malformed_; }

  void receive_nmt(const CanFrame& frame) {
    namespace cia402 = drivers::cia402;
    if (frame.length != 2) return malformed();
    const std::uint8_t target = frame.data[1];
    for (std::size_t w = 0; w < kWheels; ++w) {
      if (target != 0 && target != node_of(w)) continue;
      Drive& drive = drives_[w];
      switch (frame.data[0]) {
        case static_cast<std::uint8_t>(cia402::NmtCommand::kStart):
          drive.nmt = cia402::NmtState::kOperational;
          drive.last_rpdo_ns = -1;
          break;
        case static_cast<std::uint8_t>(cia402::NmtCommand::kStop):
          drive.nmt = cia402::NmtState::kStopped;
          break;
        case static_cast<std::uint8_t>(cia402::NmtCommand::kPreOperational):
          drive.nmt = cia402::NmtState::kPreOperational;
          break;
        case static_cast<std::uint8_t>(cia402::NmtCommand::kResetNode):
        case static_cast<std::uint8_t>(cia402::NmtCommand::kResetCommunication):
          drive = Drive{};
          break;
        default:
          return malformed();
      }
    }
  }

  void receive_sdo(Drive& drive, std::uint8_t node, const CanFrame& frame) {
    namespace cia402 = drivers::cia402;
    if (frame.length != 8) return malformed();
    cia402::SdoAnswer answer;
    answer.index = drivers::payload::get<std::uint16_t>(frame, 1);
    const auto set_mode = cia402::encode_set_profile_velocity_mode(node);
    if (set_mode && frame.data == set_mode->data) {
      drive.mode = cia402::kProfileVelocityMode;
      answer.acknowledged = true;
    } else if (frame.data[0] == 0x40 && answer.index == cia402::kErrorCode && frame.data[3] == 0) {
      answer.uploaded = true;
      answer.value = drive.error_code;
    } else {
      answer.abort_code = 0x06020000U;  // object does not exist in the object dictionary
    }
    pending_sdo_answers_[static_cast<std::size_t>(node - parameters_.first_node_id)] =
        cia402::encode_sdo_response(node, answer);
  }

  /// CiA 402's transitions on the controlword (the profile's table; 2-12, 15, 16).
  static void apply_controlword(Drive& drive, std::uint16_t word) {
    using drivers::cia402::DriveState;
    const bool shutdown = (word & 0x87U) == 0x06U;
    const bool switch_on = (word & 0x8FU) == 0x07U;
    const bool enable = (word & 0x8FU) == 0x0FU;
    const bool disable_voltage = (word & 0x82U) == 0x00U;
    const bool quick_stop = (word & 0x86U) == 0x02U;
    const bool fault_reset = (word & 0x80U) != 0 && (drive.last_controlword & 0x80U) == 0;
    drive.last_controlword = word;
    switch (drive.state) {
      case DriveState::kSwitchOnDisabled:
        if (shutdown) drive.state = DriveState::kReadyToSwitchOn;
        break;
      case DriveState::kReadyToSwitchOn:
        if (switch_on)
          drive.state = DriveState::kSwitchedOn;
        else if (disable_voltage || quick_stop)
          drive.state = DriveState::kSwitchOnDisabled;
        break;
      case DriveState::kSwitchedOn:
        if (enable)
          drive.state = DriveState::kOperationEnabled;
        else if (shutdown)
          drive.state = DriveState::kReadyToSwitchOn;
        else if (disable_voltage || quick_stop)
          drive.state = DriveState::kSwitchOnDisabled;
        break;
      case DriveState::kOperationEnabled:
        if (switch_on)
          drive.state = DriveState::kSwitchedOn;
        else if (shutdown)
          drive.state = DriveState::kReadyToSwitchOn;
        else if (disable_voltage)
          drive.state = DriveState::kSwitchOnDisabled;
        else if (quick_stop)
          drive.state = DriveState::kQuickStopActive;
        break;
      case DriveState::kQuickStopActive:
        if (disable_voltage) drive.state = DriveState::kSwitchOnDisabled;
        break;
      case DriveState::kFault:
        if (fault_reset) {
          drive.state = DriveState::kSwitchOnDisabled;
          drive.pending_error_reset = true;
          drive.error_code = 0;
          drive.stall.reset();
        }
        break;
      case DriveState::kNotReadyToSwitchOn:
      case DriveState::kFaultReactionActive:
      case DriveState::kUnknown:
        break;
    }
  }

  void fault(Drive& drive, std::uint8_t node, std::uint16_t code, BoardFrameSink& sink) {
    if (drive.state == drivers::cia402::DriveState::kFault) return;
    drive.state = drivers::cia402::DriveState::kFault;
    drive.error_code = code;
    drive.target_velocity = 0;
    // Error register 0x1001: bit 0 generic, bit 4 communication.
    const std::uint8_t reg = (code & 0xF000U) == 0x8000U ? 0x11 : 0x01;
    send(drivers::cia402::encode_emergency(node, {code, reg}), sink);
  }

  static void send(const std::optional<CanFrame>& frame, BoardFrameSink& sink) {
    if (frame) sink.send(*frame);
  }

  BoardParameters parameters_;
  std::array<Drive, kWheels> drives_{};
  std::array<std::optional<CanFrame>, kWheels> pending_sdo_answers_{};
  std::int64_t last_host_heartbeat_ns_ = -1;
  std::int64_t last_heartbeat_ns_ = -1;
};

}  // namespace

std::unique_ptr<DriveBoard> make_stm32_board(const BoardParameters& parameters) {
  return std::make_unique<Stm32Board>(parameters);
}

std::unique_ptr<DriveBoard> make_cia402_drives(const BoardParameters& parameters) {
  return std::make_unique<Cia402Drives>(parameters);
}

}  // namespace omniflow::drive_board
