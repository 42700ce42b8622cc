#include "omniflow/drivers/stm32_drive_protocol.hpp"

#include "omniflow/drivers/can_payload.hpp"

#include <cmath>
#include <limits>

namespace omniflow::drivers::stm32 {

namespace {

using payload::frame_of;
using payload::get;
using payload::put;

bool valid_wheel(int wheel) {
  return wheel >= 1 && wheel <= kWheels;
}

constexpr std::uint8_t kAllFaults = kOvercurrent | kStall | kUndervoltage | kWatchdog;

}  // namespace

std::string_view to_string(DecodeError error) {
  switch (error) {
    case DecodeError::kUnknownId:
      return "unknown identifier";
    case DecodeError::kWrongLength:
      return "wrong data length";
    case DecodeError::kOutOfRange:
      return "value out of range";
    case DecodeError::kReservedBits:
      return "reserved bits set";
    case DecodeError::kExtendedId:
      return "extended identifier";
  }
  return "?";
}

std::optional<CanFrame> encode(const Message& message) {
  struct Encoder {
    std::optional<CanFrame> operator()(const Enable& m) const {
      CanFrame frame = frame_of(kEnableId, 1);
      frame.data[0] = static_cast<std::uint8_t>(m.command);
      return frame;
    }
    std::optional<CanFrame> operator()(const HostHeartbeat& m) const {
      CanFrame frame = frame_of(kHostHeartbeatId, 1);
      frame.data[0] = m.counter;
      return frame;
    }
    std::optional<CanFrame> operator()(const Setpoint& m) const {
      if (!valid_wheel(m.wheel) || !std::isfinite(m.speed_rad_per_s) ||
          std::abs(m.speed_rad_per_s) > kMaxSetpointRadPerS) {
        return std::nullopt;
      }
      CanFrame frame = frame_of(kSetpointBaseId + static_cast<std::uint32_t>(m.wheel), 5);
      put<std::int32_t>(
          frame, 0,
          static_cast<std::int32_t>(std::lround(m.speed_rad_per_s / kSetpointRadPerSPerUnit)));
      frame.data[4] = m.counter;
      return frame;
    }
    std::optional<CanFrame> operator()(const Feedback& m) const {
      const double units = std::round(m.speed_rad_per_s / kFeedbackSpeedRadPerSPerUnit);
      // The full int16 range, -32768 included: a decoder that reads it must be able to
      // encode it back (found by fuzz_can_frame).
      if (!valid_wheel(m.wheel) || !std::isfinite(units) ||
          units < std::numeric_limits<std::int16_t>::min() ||
          units > std::numeric_limits<std::int16_t>::max()) {
        return std::nullopt;
      }
      CanFrame frame = frame_of(kFeedbackBaseId + static_cast<std::uint32_t>(m.wheel), 7);
      put<std::int32_t>(frame, 0, m.position_counts);
      put<std::int16_t>(frame, 4, static_cast<std::int16_t>(units));
      frame.data[6] = m.counter;
      return frame;
    }
    std::optional<CanFrame> operator()(const BoardStatus& m) const {
      const double decivolts = std::round(m.supply_voltage_v * 10.0);
      if (!std::isfinite(decivolts) || decivolts < 0.0 || decivolts > 255.0) return std::nullopt;
      CanFrame frame = frame_of(kBoardStatusId, 6);
      frame.data[0] = static_cast<std::uint8_t>(m.state);
      frame.data[1] = m.counter;
      for (int w = 0; w < kWheels; ++w) {
        if ((m.faults[w] & ~kAllFaults) != 0) return std::nullopt;
        frame.data[static_cast<std::size_t>(2 + w)] = m.faults[w];
      }
      frame.data[5] = static_cast<std::uint8_t>(decivolts);
      return frame;
    }
  };
  return std::visit(Encoder{}, message);
}

Decoded decode(const CanFrame& frame) {
  auto fail = [](DecodeError error) { return Decoded{std::nullopt, error}; };
  if (frame.extended) return fail(DecodeError::kExtendedId);
  const std::uint32_t id = frame.id;
  if (id == kEnableId) {
    if (frame.length != 1) return fail(DecodeError::kWrongLength);
    if (frame.data[0] > static_cast<std::uint8_t>(EnableCommand::kResetFaults))
      return fail(DecodeError::kOutOfRange);
    return {Enable{static_cast<EnableCommand>(frame.data[0])}, {}};
  }
  if (id == kHostHeartbeatId) {
    if (frame.length != 1) return fail(DecodeError::kWrongLength);
    return {HostHeartbeat{frame.data[0]}, {}};
  }
  if (id == kBoardStatusId) {
    if (frame.length != 6) return fail(DecodeError::kWrongLength);
    if (frame.data[0] > static_cast<std::uint8_t>(BoardState::kFault))
      return fail(DecodeError::kOutOfRange);
    BoardStatus status;
    status.state = static_cast<BoardState>(frame.data[0]);
    status.counter = frame.data[1];
    for (int w = 0; w < kWheels; ++w) {
      const std::uint8_t bits = frame.data[static_cast<std::size_t>(2 + w)];
      if ((bits & ~kAllFaults) != 0) return fail(DecodeError::kReservedBits);
      status.faults[w] = bits;
    }
    status.supply_voltage_v = frame.data[5] / 10.0;
    return {status, {}};
  }
  if (id > kSetpointBaseId && id <= kSetpointBaseId + kWheels) {
    if (frame.length != 5) return fail(DecodeError::kWrongLength);
    Setpoint setpoint;
    setpoint.wheel = static_cast<int>(id - kSetpointBaseId);
    setpoint.speed_rad_per_s = get<std::int32_t>(frame, 0) * kSetpointRadPerSPerUnit;
    if (std::abs(setpoint.speed_rad_per_s) > kMaxSetpointRadPerS)
      return fail(DecodeError::kOutOfRange);
    setpoint.counter = frame.data[4];
    return {setpoint, {}};
  }
  if (id > kFeedbackBaseId && id <= kFeedbackBaseId + kWheels) {
    if (frame.length != 7) return fail(DecodeError::kWrongLength);
    Feedback feedback;
    feedback.wheel = static_cast<int>(id - kFeedbackBaseId);
    feedback.position_counts = get<std::int32_t>(frame, 0);
    feedback.speed_rad_per_s = get<std::int16_t>(frame, 4) * kFeedbackSpeedRadPerSPerUnit;
    feedback.counter = frame.data[6];
    return {feedback, {}};
  }
  return fail(DecodeError::kUnknownId);
}

}  // namespace omniflow::drivers::stm32
