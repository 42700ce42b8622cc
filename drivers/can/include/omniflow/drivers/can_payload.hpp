// Little-endian fields in a CAN frame's data bytes, as both drive protocols lay them out (the
// STM32 and CANopen are little-endian), and the constructor of an empty frame.
#pragma once

#include <cstdint>
#include <type_traits>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drivers::payload {

inline CanFrame frame_of(std::uint32_t id, std::uint8_t length) {
  CanFrame frame;
  frame.id = id;
  frame.length = length;
  return frame;
}

/// Writes `value` (any integer up to 32 bits) at byte `at`, least significant byte first.
template <class Integer>
void put(CanFrame& frame, int at, Integer value) {
  static_assert(std::is_integral_v<Integer> && sizeof(Integer) <= 4);
  const auto bits = static_cast<std::make_unsigned_t<Integer>>(value);
  for (int i = 0; i < static_cast<int>(sizeof(Integer)); ++i)
    frame.data[static_cast<std::size_t>(at + i)] = static_cast<std::uint8_t>(bits >> (8 * i));
}

/// Reads an `Integer` at byte `at`, least significant byte first.
template <class Integer>
Integer get(const CanFrame& frame, int at) {
  static_assert(std::is_integral_v<Integer> && sizeof(Integer) <= 4);
  std::uint32_t bits = 0;
  for (int i = 0; i < static_cast<int>(sizeof(Integer)); ++i)
    bits |= static_cast<std::uint32_t>(frame.data[static_cast<std::size_t>(at + i)]) << (8 * i);
  return static_cast<Integer>(static_cast<std::make_unsigned_t<Integer>>(bits));
}

}  // namespace omniflow::drivers::payload
