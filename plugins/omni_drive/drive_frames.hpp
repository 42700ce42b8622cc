// Reading the setpoints back out of a tick's frames (tests and benchmarks check what went on
// the bus, not what the node meant to send).
#pragma once

#include <array>
#include <optional>
#include <string_view>
#include <variant>

#include "omniflow/drivers/can_port.hpp"
#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace omniflow::drive {

/// The three setpoints in one tick's frames from the host (rad/s for the STM32 board, the
/// drives' velocity units for CiA 402), or nullopt when the tick did not carry all three.
inline std::optional<std::array<double, 3>> setpoints_in(const CanFrames& tick,
                                                         std::string_view protocol,
                                                         std::uint8_t first_node_id = 1) {
  namespace stm32 = drivers::stm32;
  namespace cia402 = drivers::cia402;
  std::array<double, 3> speeds{};
  int seen = 0;
  for (const auto& record : tick.frames) {
    const auto frame = drivers::from_record(record);
    if (protocol == "stm32") {
      const auto decoded = stm32::decode(frame);
      if (!decoded.message) continue;
      if (const auto* setpoint = std::get_if<stm32::Setpoint>(&*decoded.message)) {
        speeds[static_cast<std::size_t>(setpoint->wheel - 1)] = setpoint->speed_rad_per_s;
        ++seen;
      }
      continue;
    }
    for (std::size_t w = 0; w < 3; ++w) {
      const auto node = static_cast<std::uint8_t>(first_node_id + w);
      if (const auto pdo = cia402::decode_rpdo1(frame, node); pdo.value) {
        speeds[w] = pdo.value->target_velocity;
        ++seen;
      }
    }
  }
  if (seen != 3) return std::nullopt;
  return speeds;
}

inline bool all_zero(const std::array<double, 3>& speeds) {
  return speeds[0] == 0.0 && speeds[1] == 0.0 && speeds[2] == 0.0;
}

}  // namespace omniflow::drive
