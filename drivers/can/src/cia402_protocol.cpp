#include "omniflow/drivers/cia402_protocol.hpp"

#include "omniflow/drivers/can_payload.hpp"

namespace omniflow::drivers::cia402 {

namespace {

bool valid_node(std::uint8_t node_id) {
  return node_id >= 1 && node_id <= 127;
}

using payload::frame_of;
using payload::get;
using payload::put;

template <class T>
Decoded<T> fail(DecodeError error) {
  return {std::nullopt, error};
}

template <class T>
std::optional<DecodeError> check(const CanFrame& frame, std::uint32_t base, std::uint8_t node_id,
                                 std::uint8_t length) {
  if (!valid_node(node_id)) return DecodeError::kBadNodeId;
  if (frame.extended || frame.id != base + node_id) return DecodeError::kWrongId;
  if (frame.length != length) return DecodeError::kWrongLength;
  return std::nullopt;
}

// Both PDOs map a 16-bit word (controlword or statusword) and a 32-bit velocity, 6 bytes.
std::optional<CanFrame> encode_word_and_velocity(std::uint32_t base, std::uint8_t node_id,
                                                 std::uint16_t word, std::int32_t velocity) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(base + node_id, 6);
  put<std::uint16_t>(frame, 0, word);
  put<std::uint32_t>(frame, 2, static_cast<std::uint32_t>(velocity));
  return frame;
}

template <class T>
Decoded<T> decode_word_and_velocity(const CanFrame& frame, std::uint32_t base,
                                    std::uint8_t node_id) {
  if (const auto error = check<T>(frame, base, node_id, 6)) return fail<T>(*error);
  return {T{get<std::uint16_t>(frame, 0), static_cast<std::int32_t>(get<std::uint32_t>(frame, 2))},
          {}};
}

}  // namespace

std::string_view to_string(DriveState state) {
  switch (state) {
    case DriveState::kNotReadyToSwitchOn:
      return "not ready to switch on";
    case DriveState::kSwitchOnDisabled:
      return "switch on disabled";
    case DriveState::kReadyToSwitchOn:
      return "ready to switch on";
    case DriveState::kSwitchedOn:
      return "switched on";
    case DriveState::kOperationEnabled:
      return "operation enabled";
    case DriveState::kQuickStopActive:
      return "quick stop active";
    case DriveState::kFaultReactionActive:
      return "fault reaction active";
    case DriveState::kFault:
      return "fault";
    case DriveState::kUnknown:
      return "unknown";
  }
  return "?";
}

std::string_view to_string(DecodeError error) {
  switch (error) {
    case DecodeError::kWrongId:
      return "not this node's frame";
    case DecodeError::kWrongLength:
      return "wrong data length";
    case DecodeError::kBadNodeId:
      return "node id outside 1-127";
    case DecodeError::kOutOfRange:
      return "value out of range";
  }
  return "?";
}

std::uint16_t statusword_of(DriveState state) {
  switch (state) {
    case DriveState::kNotReadyToSwitchOn:
      return 0x0000;
    case DriveState::kSwitchOnDisabled:
      return 0x0040;
    case DriveState::kReadyToSwitchOn:
      return 0x0021;
    case DriveState::kSwitchedOn:
      return 0x0023;
    case DriveState::kOperationEnabled:
      return 0x0027;
    case DriveState::kQuickStopActive:
      return 0x0007;
    case DriveState::kFaultReactionActive:
      return 0x000F;
    case DriveState::kFault:
    case DriveState::kUnknown:
      break;
  }
  return 0x0008;
}

DriveState state_of(std::uint16_t statusword) {
  // CiA 402's table: bits 0-3 and 6 (mask 0x4F) for the states without quick stop, bit 5 too
  // (mask 0x6F) for those it distinguishes.
  const std::uint16_t low = statusword & 0x4F;
  const std::uint16_t with_quick_stop = statusword & 0x6F;
  if (low == 0x00) return DriveState::kNotReadyToSwitchOn;
  if (low == 0x40) return DriveState::kSwitchOnDisabled;
  if (with_quick_stop == 0x21) return DriveState::kReadyToSwitchOn;
  if (with_quick_stop == 0x23) return DriveState::kSwitchedOn;
  if (with_quick_stop == 0x27) return DriveState::kOperationEnabled;
  if (with_quick_stop == 0x07) return DriveState::kQuickStopActive;
  if (low == 0x0F) return DriveState::kFaultReactionActive;
  if (low == 0x08) return DriveState::kFault;
  return DriveState::kUnknown;
}

std::uint16_t next_controlword_towards_operation(DriveState state,
                                                 std::uint16_t previous_controlword) {
  switch (state) {
    case DriveState::kSwitchOnDisabled:
      return kShutdown;
    case DriveState::kReadyToSwitchOn:
      return kSwitchOn;
    case DriveState::kSwitchedOn:
    case DriveState::kOperationEnabled:
      return kEnableOperation;
    case DriveState::kFault:
      // The reset acts on bit 7's rising edge: one controlword without it first.
      return (previous_controlword & kFaultReset) != 0 ? kDisableVoltage : kFaultReset;
    case DriveState::kQuickStopActive:  // leaves only through disable voltage
    case DriveState::kNotReadyToSwitchOn:
    case DriveState::kFaultReactionActive:
    case DriveState::kUnknown:
      return kDisableVoltage;
  }
  return kDisableVoltage;
}

std::optional<CanFrame> encode_nmt(NmtCommand command, std::uint8_t node_id) {
  if (node_id > 127) return std::nullopt;
  CanFrame frame = frame_of(kNmtId, 2);
  frame.data[0] = static_cast<std::uint8_t>(command);
  frame.data[1] = node_id;
  return frame;
}

std::optional<CanFrame> encode_sync() {
  return frame_of(kSyncId, 0);
}

std::optional<CanFrame> encode_heartbeat(std::uint8_t node_id, NmtState state) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(kHeartbeatBase + node_id, 1);
  frame.data[0] = static_cast<std::uint8_t>(state);
  return frame;
}

std::optional<CanFrame> encode_rpdo1(std::uint8_t node_id, const VelocityCommand& command) {
  return encode_word_and_velocity(kRpdo1Base, node_id, command.controlword,
                                  command.target_velocity);
}

std::optional<CanFrame> encode_tpdo1(std::uint8_t node_id, const VelocityFeedback& feedback) {
  return encode_word_and_velocity(kTpdo1Base, node_id, feedback.statusword,
                                  feedback.velocity_actual);
}

std::optional<CanFrame> encode_emergency(std::uint8_t node_id, const Emergency& emergency) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(kEmergencyBase + node_id, 8);
  put<std::uint16_t>(frame, 0, emergency.error_code);
  frame.data[2] = emergency.error_register;
  return frame;
}

std::optional<CanFrame> encode_set_profile_velocity_mode(std::uint8_t node_id) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(kSdoRequestBase + node_id, 8);
  frame.data[0] = 0x2F;  // expedited download, size indicated, 1 byte
  put<std::uint16_t>(frame, 1, kModesOfOperation);
  frame.data[3] = 0;  // sub-index
  frame.data[4] = static_cast<std::uint8_t>(kProfileVelocityMode);
  return frame;
}

std::optional<CanFrame> encode_sdo_upload_request(std::uint8_t node_id, std::uint16_t index) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(kSdoRequestBase + node_id, 8);
  frame.data[0] = 0x40;  // initiate upload
  put<std::uint16_t>(frame, 1, index);
  return frame;
}

std::optional<CanFrame> encode_sdo_response(std::uint8_t node_id, const SdoAnswer& answer) {
  if (!valid_node(node_id)) return std::nullopt;
  CanFrame frame = frame_of(kSdoResponseBase + node_id, 8);
  put<std::uint16_t>(frame, 1, answer.index);
  if (answer.acknowledged) {
    frame.data[0] = 0x60;
  } else if (answer.uploaded) {
    if (answer.value > 0xFFFF) return std::nullopt;
    frame.data[0] = 0x4B;  // expedited upload, size indicated, 2 bytes
    put<std::uint16_t>(frame, 4, static_cast<std::uint16_t>(answer.value));
  } else {
    frame.data[0] = 0x80;
    put<std::uint32_t>(frame, 4, answer.abort_code);
  }
  return frame;
}

Decoded<NmtState> decode_heartbeat(const CanFrame& frame, std::uint8_t node_id) {
  if (const auto error = check<NmtState>(frame, kHeartbeatBase, node_id, 1))
    return fail<NmtState>(*error);
  switch (frame.data[0]) {
    case 0x00:
    case 0x04:
    case 0x05:
    case 0x7F:
      return {static_cast<NmtState>(frame.data[0]), {}};
    default:
      return fail<NmtState>(DecodeError::kOutOfRange);
  }
}

Decoded<VelocityCommand> decode_rpdo1(const CanFrame& frame, std::uint8_t node_id) {
  return decode_word_and_velocity<VelocityCommand>(frame, kRpdo1Base, node_id);
}

Decoded<VelocityFeedback> decode_tpdo1(const CanFrame& frame, std::uint8_t node_id) {
  return decode_word_and_velocity<VelocityFeedback>(frame, kTpdo1Base, node_id);
}

Decoded<Emergency> decode_emergency(const CanFrame& frame, std::uint8_t node_id) {
  if (const auto error = check<Emergency>(frame, kEmergencyBase, node_id, 8))
    return fail<Emergency>(*error);
  return {Emergency{get<std::uint16_t>(frame, 0), frame.data[2]}, {}};
}

Decoded<SdoAnswer> decode_sdo_response(const CanFrame& frame, std::uint8_t node_id) {
  if (const auto error = check<SdoAnswer>(frame, kSdoResponseBase, node_id, 8))
    return fail<SdoAnswer>(*error);
  SdoAnswer answer;
  answer.index = get<std::uint16_t>(frame, 1);
  const std::uint8_t command = frame.data[0];
  if (command == 0x60) {
    answer.acknowledged = true;
  } else if ((command & 0xF3U) == 0x43U) {
    // Expedited upload with size: bits 2-3 say how many of the four data bytes are unused.
    const int unused = (command >> 2) & 0x3;
    answer.uploaded = true;
    answer.value = get<std::uint32_t>(frame, 4) & (0xFFFFFFFFU >> (8 * unused));
  } else if (command == 0x80) {
    answer.abort_code = get<std::uint32_t>(frame, 4);
  } else {
    return fail<SdoAnswer>(DecodeError::kOutOfRange);
  }
  return {answer, {}};
}

}  // namespace omniflow::drivers::cia402
