// Fuzz target: the CDR decoder of every message type (replay and `log export` decode recorded
// bytes with it). Any bytes must decode or throw std::runtime_error; what decodes must encode
// back to bytes that decode to the same message.
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "omniflow/message_types.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  for (const auto& type : omniflow::message_types()) {
    auto storage = type.make_storage(2);
    try {
      type.deserialize(bytes, storage->slot(0));
    } catch (const std::runtime_error&) {
      continue;
    }
    std::vector<std::uint8_t> encoded(type.serialized_size(storage->slot(0)));
    type.serialize(storage->slot(0), encoded.data());
    type.deserialize(encoded, storage->slot(1));
    std::vector<std::uint8_t> again(type.serialized_size(storage->slot(1)));
    type.serialize(storage->slot(1), again.data());
    if (again != encoded) __builtin_trap();  // a round trip must be exact
  }
  return 0;
}
