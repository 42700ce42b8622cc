// Fuzz target: the drive protocols' CAN decoders (drivers/can: the STM32 board and CiA 402).
// Any frame, whatever its id, length (including lengths beyond 8) and bytes, decodes to a
// message or to a named error; what decodes encodes back to the same identifier and bytes.
#include <cstdint>
#include <cstring>

#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace {

bool same(const omniflow::drivers::CanFrame& a,
          const std::optional<omniflow::drivers::CanFrame>& b) {
  return b && a.id == b->id && a.length == b->length &&
         std::memcmp(a.data.data(), b->data.data(), a.length) == 0;
}

// The CiA 402 decoders, for the node the frame's id names.
void check_cia402(const omniflow::drivers::CanFrame& frame) {
  namespace cia402 = omniflow::drivers::cia402;
  const auto node = static_cast<std::uint8_t>(frame.id & 0x7F);
  if (const auto tpdo = cia402::decode_tpdo1(frame, node); tpdo.value) {
    if (!same(frame, cia402::encode_tpdo1(node, *tpdo.value))) __builtin_trap();
  }
  if (const auto rpdo = cia402::decode_rpdo1(frame, node); rpdo.value) {
    if (!same(frame, cia402::encode_rpdo1(node, *rpdo.value))) __builtin_trap();
  }
  if (const auto beat = cia402::decode_heartbeat(frame, node); beat.value) {
    if (!same(frame, cia402::encode_heartbeat(node, *beat.value))) __builtin_trap();
  }
  if (const auto emergency = cia402::decode_emergency(frame, node); emergency.value) {
    const auto again = cia402::encode_emergency(node, *emergency.value);  // without the
    if (!again || std::memcmp(again->data.data(), frame.data.data(), 3) != 0) __builtin_trap();
  }  // manufacturer bytes, which the codec does not keep
  // An SDO answer's meaning survives a re-encoding (uploads as two bytes when they fit).
  if (const auto sdo = cia402::decode_sdo_response(frame, node); sdo.value) {
    if (const auto again = cia402::encode_sdo_response(node, *sdo.value)) {
      const auto back = cia402::decode_sdo_response(*again, node);
      if (!back.value || back.value->index != sdo.value->index ||
          back.value->acknowledged != sdo.value->acknowledged ||
          back.value->uploaded != sdo.value->uploaded ||
          (sdo.value->uploaded && back.value->value != sdo.value->value) ||
          (!sdo.value->acknowledged && !sdo.value->uploaded &&
           back.value->abort_code != sdo.value->abort_code))
        __builtin_trap();
    } else if (!(sdo.value->uploaded && sdo.value->value > 0xFFFF)) {
      __builtin_trap();  // only a value wider than two bytes may not re-encode
    }
  }
  (void)cia402::to_string(
      cia402::state_of(static_cast<std::uint16_t>(frame.data[0] | (frame.data[1] << 8))));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  omniflow::drivers::CanFrame frame;
  frame.id =
      (static_cast<std::uint32_t>(data[0]) | (static_cast<std::uint32_t>(data[1]) << 8)) & 0x7FF;
  frame.extended = (data[1] & 0x80) != 0;
  frame.length = static_cast<std::uint8_t>(data[2] & 0x0F);  // 9-15: invalid, must be refused
  std::memcpy(frame.data.data(), data + 3, std::min<std::size_t>(size - 3, 8));
  check_cia402(frame);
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
