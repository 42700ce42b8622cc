#include "drive_link.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <variant>

#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace omniflow::drive {

namespace {

using drivers::CanFrame;

/// True once per period: at the first call and then whenever `period_ns` has passed.
bool due(std::int64_t& last_ns, std::int64_t now_ns, std::int64_t period_ns) {
  if (last_ns >= 0 && now_ns - last_ns < period_ns) return false;
  last_ns = now_ns;
  return true;
}

class Stm32Link final : public DriveLink {
 public:
  void receive(const CanFrame& frame, std::int64_t now_ns) override {
    namespace stm32 = drivers::stm32;
    const stm32::Decoded decoded = stm32::decode(frame);
    if (!decoded.message) {
      // Other nodes may share the bus: an unknown id is theirs, not a malformed frame.
      if (decoded.error != stm32::DecodeError::kUnknownId) ++observation_.frames_malformed;
      return;
    }
    if (const auto* feedback = std::get_if<stm32::Feedback>(&*decoded.message)) {
      const auto w = static_cast<std::size_t>(feedback->wheel - 1);
      observation_.feedback_ns[w] = now_ns;
      observation_.speed_rad_per_s[w] = feedback->speed_rad_per_s;
      observation_.fresh[w] = true;
    } else if (const auto* status = std::get_if<stm32::BoardStatus>(&*decoded.message)) {
      board_state_ = status->state;
      observation_.heartbeat_ns.fill(now_ns);
      bool only_watchdog = true;
      for (std::size_t w = 0; w < kWheels; ++w) {
        observation_.wheel_faults[w] = status->faults[w];
        if ((status->faults[w] & ~stm32::kWatchdog) != 0) only_watchdog = false;
      }
      const bool fault = status->state == stm32::BoardState::kFault;
      observation_.communication_fault = fault && only_watchdog;
      observation_.drive_fault = fault && !only_watchdog;
      observation_.all_enabled = status->state == stm32::BoardState::kEnabled;
    }
    // Enable, heartbeat and setpoints are the host's own messages (another host's, if seen).
  }

  void send_cycle(std::int64_t now_ns, const WheelSpeedArray& setpoint, bool hold_zero,
                  FrameSink& sink) override {
    namespace stm32 = drivers::stm32;
    if (due(last_housekeeping_ns_, now_ns, kHousekeepingPeriodNs)) {
      send(stm32::HostHeartbeat{heartbeat_counter_++}, sink);
      // Bring the board to enabled: a watchdog fault is reset (the host is back), other
      // faults are left for a person to look at.
      if (observation_.heartbeat_ns[0] >= 0) {
        if (board_state_ == stm32::BoardState::kDisabled) {
          send(stm32::Enable{stm32::EnableCommand::kEnable}, sink);
        } else if (observation_.communication_fault) {
          send(stm32::Enable{stm32::EnableCommand::kResetFaults}, sink);
        }
      }
    }
    for (int w = 1; w <= kWheels; ++w) {
      const double speed = hold_zero ? 0.0 : setpoint[static_cast<std::size_t>(w - 1)];
      send(stm32::Setpoint{w, clamp(speed), setpoint_counter_}, sink);
    }
    ++setpoint_counter_;
  }

 private:
  static double clamp(double speed) {
    if (!std::isfinite(speed)) return 0.0;
    return std::clamp(speed, -drivers::stm32::kMaxSetpointRadPerS,
                      drivers::stm32::kMaxSetpointRadPerS);
  }
  static void send(const drivers::stm32::Message& message, FrameSink& sink) {
    if (const auto frame = drivers::stm32::encode(message)) sink.send(*frame);
  }

  drivers::stm32::BoardState board_state_ = drivers::stm32::BoardState::kDisabled;
  std::int64_t last_housekeeping_ns_ = -1;
  std::uint8_t heartbeat_counter_ = 0;
  std::uint8_t setpoint_counter_ = 0;
};

class Cia402Link final : public DriveLink {
 public:
  explicit Cia402Link(const Cia402LinkParameters& parameters) : parameters_(parameters) {}

  void receive(const CanFrame& frame, std::int64_t now_ns) override {
    namespace cia402 = drivers::cia402;
    if (frame.extended) return;
    for (std::size_t w = 0; w < kWheels; ++w) {
      const auto node = static_cast<std::uint8_t>(parameters_.first_node_id + w);
      Drive& drive = drives_[w];
      if (frame.id == cia402::kTpdo1Base + node) {
        const auto pdo = cia402::decode_tpdo1(frame, node);
        if (!pdo.value) return malformed();
        drive.state = cia402::state_of(pdo.value->statusword);
        observation_.feedback_ns[w] = now_ns;
        observation_.speed_rad_per_s[w] =
            pdo.value->velocity_actual / parameters_.velocity_units_per_rad_per_s;
        observation_.fresh[w] = true;
      } else if (frame.id == cia402::kHeartbeatBase + node) {
        const auto heartbeat = cia402::decode_heartbeat(frame, node);
        if (!heartbeat.value) return malformed();
        // A boot-up message: the drive restarted and forgot its mode of operation.
        if (*heartbeat.value == cia402::NmtState::kBootUp) drive.mode_acknowledged = false;
        drive.nmt = *heartbeat.value;
        observation_.heartbeat_ns[w] = now_ns;
      } else if (frame.id == cia402::kEmergencyBase + node) {
        const auto emergency = cia402::decode_emergency(frame, node);
        if (!emergency.value) return malformed();
        drive.emergency_code = emergency.value->error_code;
        observation_.wheel_faults[w] = emergency.value->error_register;
      } else if (frame.id == cia402::kSdoResponseBase + node) {
        const auto answer = cia402::decode_sdo_response(frame, node);
        if (!answer.value) return malformed();
        if (answer.value->index == cia402::kModesOfOperation) {
          drive.mode_acknowledged = answer.value->acknowledged;
          drive.mode_refused = !answer.value->acknowledged;
        } else if (answer.value->index == cia402::kErrorCode && answer.value->uploaded) {
          drive.emergency_code = static_cast<std::uint16_t>(answer.value->value);
        }
      } else {
        continue;
      }
      break;
    }
    update_summary();
  }

  void send_cycle(std::int64_t now_ns, const WheelSpeedArray& setpoint, bool hold_zero,
                  FrameSink& sink) override {
    namespace cia402 = drivers::cia402;
    const bool housekeeping = due(last_housekeeping_ns_, now_ns, kHousekeepingPeriodNs);
    if (housekeeping) {
      send(cia402::encode_heartbeat(parameters_.host_node_id, cia402::NmtState::kOperational),
           sink);
    }
    bool any_operational = false;
    for (std::size_t w = 0; w < kWheels; ++w) {
      const auto node = static_cast<std::uint8_t>(parameters_.first_node_id + w);
      Drive& drive = drives_[w];
      if (observation_.heartbeat_ns[w] < 0) continue;  // not heard from yet
      if (drive.nmt != cia402::NmtState::kOperational) {
        // Configure, then start: one request per housekeeping period until it takes.
        if (housekeeping && !drive.mode_refused) {
          send(drive.mode_acknowledged ? cia402::encode_nmt(cia402::NmtCommand::kStart, node)
                                       : cia402::encode_set_profile_velocity_mode(node),
               sink);
        }
        continue;
      }
      any_operational = true;
      // A fault whose EMCY was lost (sent while the bus was off): ask the drive why.
      if (housekeeping && drive.state == cia402::DriveState::kFault && drive.emergency_code == 0)
        send(cia402::encode_sdo_upload_request(node, cia402::kErrorCode), sink);
      const bool resettable = drive.state == cia402::DriveState::kFault && communication(drive);
      std::uint16_t controlword = cia402::kDisableVoltage;
      if (drive.state != cia402::DriveState::kFault || resettable) {
        controlword =
            cia402::next_controlword_towards_operation(drive.state, drive.last_controlword);
      }
      drive.last_controlword = controlword;
      std::int32_t target = 0;
      if (!hold_zero && drive.state == cia402::DriveState::kOperationEnabled)
        target = to_units(setpoint[w]);
      send(cia402::encode_rpdo1(node, {controlword, target}), sink);
    }
    // The drives apply their RPDOs and answer with TPDO1 on SYNC.
    if (any_operational) send(cia402::encode_sync(), sink);
  }

 private:
  struct Drive final {
    drivers::cia402::NmtState nmt = drivers::cia402::NmtState::kBootUp;
    drivers::cia402::DriveState state = drivers::cia402::DriveState::kNotReadyToSwitchOn;
    std::uint16_t last_controlword = 0;
    std::uint16_t emergency_code = 0;
    bool mode_acknowledged = false;
    bool mode_refused = false;
  };

  /// CiA 301's emergency codes 0x81xx (communication: heartbeat, RPDO timeout) and 0x82xx
  /// (protocol) are over once the host talks again; other codes are the drive's own faults.
  static bool communication(const Drive& drive) {
    const unsigned group = drive.emergency_code & 0xFF00U;
    return group == 0x8100U || group == 0x8200U;
  }

  void malformed() { ++observation_.frames_malformed; }

  void update_summary() {
    namespace cia402 = drivers::cia402;
    bool enabled = true;
    bool communication_fault = false;
    bool drive_fault = false;
    for (const Drive& drive : drives_) {
      enabled = enabled && drive.nmt == cia402::NmtState::kOperational &&
                drive.state == cia402::DriveState::kOperationEnabled;
      const bool fault = drive.state == cia402::DriveState::kFault ||
                         drive.state == cia402::DriveState::kFaultReactionActive;
      if (fault && communication(drive)) communication_fault = true;
      if ((fault && !communication(drive)) || drive.mode_refused) drive_fault = true;
    }
    observation_.all_enabled = enabled;
    observation_.communication_fault = communication_fault;
    observation_.drive_fault = drive_fault;
  }

  std::int32_t to_units(double speed_rad_per_s) const {
    if (!std::isfinite(speed_rad_per_s)) return 0;
    const double units = speed_rad_per_s * parameters_.velocity_units_per_rad_per_s;
    constexpr double kLimit = std::numeric_limits<std::int32_t>::max();
    return static_cast<std::int32_t>(std::lround(std::clamp(units, -kLimit, kLimit)));
  }

  static void send(const std::optional<CanFrame>& frame, FrameSink& sink) {
    if (frame) sink.send(*frame);
  }

  Cia402LinkParameters parameters_;
  std::array<Drive, kWheels> drives_{};
  std::int64_t last_housekeeping_ns_ = -1;
};

}  // namespace

std::unique_ptr<DriveLink> make_stm32_link() {
  return std::make_unique<Stm32Link>();
}

std::unique_ptr<DriveLink> make_cia402_link(const Cia402LinkParameters& parameters) {
  return std::make_unique<Cia402Link>(parameters);
}

}  // namespace omniflow::drive
