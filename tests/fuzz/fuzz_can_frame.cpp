// Fuzz target: the STM32 drive board's CAN decoder (drivers/can). Any frame, whatever its id,
// length (including lengths beyond 8) and bytes, decodes to a message or to a named error;
// what decodes encodes back to the same identifier and the same used bytes.
#include <cstdint>
#include <cstring>

#include "omniflow/drivers/stm32_drive_protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  omniflow::drivers::CanFrame frame;
  frame.id = (static_cast<std::uint32_t>(data[0]) | (static_cast<std::uint32_t>(data[1]) << 8)) &
             0x7FF;
  frame.extended = (data[1] & 0x80) != 0;
  frame.length = static_cast<std::uint8_t>(data[2] & 0x0F);  // 9-15: invalid, must be refused
  std::memcpy(frame.data.data(), data + 3, std::min<std::size_t>(size - 3, 8));
  const auto decoded = omniflow::drivers::stm32::decode(frame);
  if (!decoded.message) {
    if (omniflow::drivers::stm32::to_string(decoded.error) == "?") __builtin_trap();
    return 0;
  }
  if (frame.length > 8 || frame.extended) __builtin_trap();  // must never have decoded
  const auto again = omniflow::drivers::stm32::encode(*decoded.message);
  if (!again || again->id != frame.id || again->length != frame.length ||
      std::memcmp(again->data.data(), frame.data.data(), frame.length) != 0) {
    __builtin_trap();  // a decoded frame is canonical: encoding gives its bytes back
  }
  return 0;
}
