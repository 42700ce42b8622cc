// CANopen (CiA 301) and the CiA 402 drive profile in profile velocity mode: the subset that a
// wheel drive needs, as codecs and the power drive system's state machine. Debian has no
// CANopen library, so this is written from the specifications' facts; the objects it uses are
// listed in docs/cia402-drive-protocol.md.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drivers::cia402 {

// CiA 301 identifiers (the pre-defined connection set): function code + node id 1-127.
inline constexpr std::uint32_t kNmtId = 0x000;
inline constexpr std::uint32_t kSyncId = 0x080;
inline constexpr std::uint32_t kEmergencyBase = 0x080;
inline constexpr std::uint32_t kTpdo1Base = 0x180;  ///< drive -> host: statusword, velocity
inline constexpr std::uint32_t kRpdo1Base = 0x200;  ///< host -> drive: controlword, target
inline constexpr std::uint32_t kSdoResponseBase = 0x580;
inline constexpr std::uint32_t kSdoRequestBase = 0x600;
inline constexpr std::uint32_t kHeartbeatBase = 0x700;

// Object dictionary entries used (index, sub-index 0).
inline constexpr std::uint16_t kErrorCode = 0x603F;  ///< the last fault's EMCY code (u16)
inline constexpr std::uint16_t kControlword = 0x6040;
inline constexpr std::uint16_t kStatusword = 0x6041;
inline constexpr std::uint16_t kModesOfOperation = 0x6060;
inline constexpr std::uint16_t kVelocityActualValue = 0x606C;
inline constexpr std::uint16_t kTargetVelocity = 0x60FF;
inline constexpr std::int8_t kProfileVelocityMode = 3;

enum class NmtCommand : std::uint8_t {
  kStart = 0x01,
  kStop = 0x02,
  kPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};

/// The NMT state a heartbeat reports.
enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};

/// The power drive system's states (CiA 402), as the statusword shows them.
enum class DriveState : std::uint8_t {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
  kUnknown,  ///< a bit pattern the profile does not define
};
std::string_view to_string(DriveState state);

/// Statusword bits 0-3, 5, 6 decide the state (bit 4, voltage enabled, does not).
DriveState state_of(std::uint16_t statusword);
/// The statusword a drive in `state` reports (those bits only): the inverse of state_of, for
/// simulated drives. kUnknown reports as a fault.
std::uint16_t statusword_of(DriveState state);

/// Controlword commands that move the state machine (bit 7, fault reset, acts on its rising
/// edge: send 0 first, then kFaultReset).
inline constexpr std::uint16_t kShutdown = 0x0006;         ///< -> ready to switch on
inline constexpr std::uint16_t kSwitchOn = 0x0007;         ///< -> switched on
inline constexpr std::uint16_t kEnableOperation = 0x000F;  ///< -> operation enabled
inline constexpr std::uint16_t kDisableVoltage = 0x0000;   ///< -> switch on disabled
inline constexpr std::uint16_t kQuickStop = 0x0002;        ///< -> quick stop active
inline constexpr std::uint16_t kFaultReset = 0x0080;       ///< fault -> switch on disabled

/// The controlword that takes a drive in `state` one step towards operation enabled (from a
/// fault: a fault reset, given that the previous controlword did not have bit 7 set).
std::uint16_t next_controlword_towards_operation(DriveState state,
                                                 std::uint16_t previous_controlword);

/// RPDO1 as mapped here: controlword (u16) then target velocity 0x60FF (i32), 6 bytes.
struct VelocityCommand final {
  std::uint16_t controlword = 0;
  std::int32_t target_velocity = 0;  ///< in the drive's velocity units
};
/// TPDO1 as mapped here: statusword (u16) then velocity actual value 0x606C (i32), 6 bytes.
struct VelocityFeedback final {
  std::uint16_t statusword = 0;
  std::int32_t velocity_actual = 0;
};
/// EMCY: error code (u16), error register 0x1001 (u8), five manufacturer bytes.
struct Emergency final {
  std::uint16_t error_code = 0;  ///< 0x0000: error reset / no error
  std::uint8_t error_register = 0;
};

enum class DecodeError : std::uint8_t { kWrongId, kWrongLength, kBadNodeId, kOutOfRange };
std::string_view to_string(DecodeError error);

/// Node ids are 1-127; every encoder refuses others.
std::optional<CanFrame> encode_nmt(NmtCommand command, std::uint8_t node_id);  // 0: all nodes
std::optional<CanFrame> encode_sync();
std::optional<CanFrame> encode_heartbeat(std::uint8_t node_id, NmtState state);
std::optional<CanFrame> encode_rpdo1(std::uint8_t node_id, const VelocityCommand& command);
std::optional<CanFrame> encode_tpdo1(std::uint8_t node_id, const VelocityFeedback& feedback);
std::optional<CanFrame> encode_emergency(std::uint8_t node_id, const Emergency& emergency);
/// The expedited SDO download that selects profile velocity mode (0x6060 := 3).
std::optional<CanFrame> encode_set_profile_velocity_mode(std::uint8_t node_id);

template <class T>
struct Decoded final {
  std::optional<T> value;
  DecodeError error = DecodeError::kWrongId;
};
Decoded<NmtState> decode_heartbeat(const CanFrame& frame, std::uint8_t node_id);
Decoded<VelocityCommand> decode_rpdo1(const CanFrame& frame, std::uint8_t node_id);
Decoded<VelocityFeedback> decode_tpdo1(const CanFrame& frame, std::uint8_t node_id);
Decoded<Emergency> decode_emergency(const CanFrame& frame, std::uint8_t node_id);
/// The drive's answer to an SDO request: a download acknowledged (0x60 for `index`), an
/// expedited upload (0x43-0x4F: `value`, 1-4 bytes), or an abort (0x80, with its code).
struct SdoAnswer final {
  bool acknowledged = false;  ///< download acknowledged
  bool uploaded = false;      ///< upload answered with `value`
  std::uint16_t index = 0;
  std::uint32_t value = 0;
  std::uint32_t abort_code = 0;
};
/// The expedited SDO upload request for (index, sub-index 0), e.g. kErrorCode after a fault
/// whose EMCY the host missed.
std::optional<CanFrame> encode_sdo_upload_request(std::uint8_t node_id, std::uint16_t index);
/// A drive's answer (the server side, for simulated drives): acknowledged download, upload of
/// a u16 value, or abort.
std::optional<CanFrame> encode_sdo_response(std::uint8_t node_id, const SdoAnswer& answer);
Decoded<SdoAnswer> decode_sdo_response(const CanFrame& frame, std::uint8_t node_id);

}  // namespace omniflow::drivers::cia402
