// Run-time knowledge of the message types in messages.hpp: channel storage and stream hashing.
#pragma once

#include <concepts>
#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#define XXH_INLINE_ALL
#include <xxhash.h>

#include "omniflow/cdr.hpp"
#include "omniflow/messages.hpp"

namespace omniflow {

/// Pre-allocated message slots of one output. Readers point into these slots (zero copy).
class ChannelStorage {
 public:
  virtual ~ChannelStorage() = default;
  virtual void* slot(std::size_t index) = 0;
  virtual std::size_t slot_count() const = 0;
};

template <class T>
class TypedChannelStorage final : public ChannelStorage {
 public:
  explicit TypedChannelStorage(std::size_t slots) : slots_(slots) {}
  void* slot(std::size_t index) override { return &slots_[index]; }
  std::size_t slot_count() const override { return slots_.size(); }

 private:
  std::vector<T> slots_;
};

/// Streaming 64-bit hash of message contents, field by field, bit-exact: two messages hash alike
/// only if every field has the same bits (so 0.0 and -0.0 differ, as a replay must notice).
class MessageHasher final {
 public:
  MessageHasher() { XXH3_64bits_reset(&state_); }
  void bytes(const void* data, std::size_t size) { XXH3_64bits_update(&state_, data, size); }
  std::uint64_t digest() const { return XXH3_64bits_digest(&state_); }

  template <class T>
  void operator()(std::string_view /*field*/, const T& value) {
    add(value);
  }

  template <class T>
  void add(const T& value) {
    if constexpr (std::is_arithmetic_v<T> || std::is_enum_v<T>) {
      bytes(&value, sizeof(T));
    } else if constexpr (requires { value.visit(*this); }) {
      value.visit(*this);
    } else if constexpr (requires {
                           value.size();
                           value.data();
                         }) {
      using Element = std::remove_cvref_t<decltype(*value.data())>;
      const std::uint64_t count = value.size();
      bytes(&count, sizeof(count));
      if constexpr (std::is_arithmetic_v<Element>) {
        bytes(value.data(), value.size() * sizeof(Element));
      } else {
        for (const auto& element : value)
          add(element);
      }
    } else {
      static_assert(sizeof(T) == 0, "field type not hashable");
    }
  }

 private:
  XXH3_state_t state_;
};

template <class T>
std::uint64_t hash_message(const T& message) {
  MessageHasher hasher;
  hasher.add(message);
  return hasher.digest();
}

struct MessageTypeInfo {
  std::string_view name;
  std::unique_ptr<ChannelStorage> (*make_storage)(std::size_t slots);
  std::uint64_t (*hash)(const void* message);
  // CDR and IDL (omniflow/cdr.hpp), for recording, replay and export.
  std::size_t (*serialized_size)(const void* message);
  void (*serialize)(const void* message, std::uint8_t* out);
  void (*deserialize)(std::span<const std::uint8_t> bytes, void* message);  ///< Throws.
  std::string (*idl_schema)();
  std::string (*idl_type_name)();
  std::vector<cdr::Leaf> (*flatten)(const void* message, bool with_sequences);
};

/// OMG IDL of every message type, in one module omniflow.
std::string message_types_idl();

/// Every type in MessageTypes, in its order.
std::span<const MessageTypeInfo> message_types();
/// nullptr when no message type has this name.
const MessageTypeInfo* find_message_type(std::string_view name);

}  // namespace omniflow
