// The paper's drive board (an STM32F103 with three motor drivers, section IV) on CAN: our own
// protocol, specified in docs/stm32-drive-protocol.md. Encoding and decoding only; the node
// above decides what to send and when.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>
#include <variant>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drivers::stm32 {

inline constexpr int kWheels = 3;

/// Identifiers (11-bit). Lower ids win arbitration: stop and heartbeat before setpoints
/// before feedback.
inline constexpr std::uint32_t kEnableId = 0x010;         ///< host -> board
inline constexpr std::uint32_t kHostHeartbeatId = 0x020;  ///< host -> board
inline constexpr std::uint32_t kBoardStatusId = 0x030;    ///< board -> host, heartbeat + faults
inline constexpr std::uint32_t kSetpointBaseId = 0x100;   ///< host -> board, + wheel (1-3)
inline constexpr std::uint32_t kFeedbackBaseId = 0x180;   ///< board -> host, + wheel (1-3)

/// Fixed-point scalings: the setpoint in mrad/s (int32), the measured speed in 0.01 rad/s
/// (int16, so +-327 rad/s), the position in encoder counts (int32, wraps).
inline constexpr double kSetpointRadPerSPerUnit = 1e-3;
inline constexpr double kFeedbackSpeedRadPerSPerUnit = 1e-2;
/// The board refuses setpoints beyond this (its motors' limit with margin).
inline constexpr double kMaxSetpointRadPerS = 200.0;

enum class EnableCommand : std::uint8_t { kDisable = 0, kEnable = 1, kResetFaults = 2 };

/// Fault bits, per wheel, in the board's status.
enum Fault : std::uint8_t {
  kOvercurrent = 1 << 0,
  kStall = 1 << 1,
  kUndervoltage = 1 << 2,
  kWatchdog = 1 << 3,  ///< no setpoint or host heartbeat within the board's timeout
};

enum class BoardState : std::uint8_t { kDisabled = 0, kEnabled = 1, kFault = 2 };

struct Enable final {
  EnableCommand command = EnableCommand::kDisable;
};
struct HostHeartbeat final {
  std::uint8_t counter = 0;
};
struct Setpoint final {
  int wheel = 1;  ///< 1-3, numbered as the paper's eq. 6
  double speed_rad_per_s = 0.0;
  std::uint8_t counter = 0;
};
struct Feedback final {
  int wheel = 1;
  std::int32_t position_counts = 0;
  double speed_rad_per_s = 0.0;
  std::uint8_t counter = 0;
};
struct BoardStatus final {
  BoardState state = BoardState::kDisabled;
  std::uint8_t counter = 0;
  std::uint8_t faults[kWheels] = {0, 0, 0};  ///< Fault bits of wheels 1-3
  double supply_voltage_v = 0.0;
};

using Message = std::variant<Enable, HostHeartbeat, Setpoint, Feedback, BoardStatus>;

/// Why a frame was not accepted. Malformed frames are counted and ignored, never applied.
enum class DecodeError : std::uint8_t {
  kUnknownId,
  kWrongLength,
  kOutOfRange,
  kReservedBits,
  kExtendedId,
};
std::string_view to_string(DecodeError error);

struct Decoded final {
  std::optional<Message> message;
  DecodeError error = DecodeError::kUnknownId;  ///< meaningful when !message
};

/// The frame for `message`, or nullopt when a value does not fit the protocol (a wheel
/// outside 1-3, a setpoint beyond kMaxSetpointRadPerS or not finite, a measured speed beyond
/// int16).
std::optional<CanFrame> encode(const Message& message);
Decoded decode(const CanFrame& frame);

}  // namespace omniflow::drivers::stm32
