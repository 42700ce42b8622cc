#include "omniflow/message_types.hpp"

#include <array>

namespace omniflow {

std::string_view to_string(Frame frame) {
  switch (frame) {
    case Frame::kWorld:
      return "world";
    case Frame::kRobot:
      return "robot";
    case Frame::kCamera:
      return "camera";
    case Frame::kUnspecified:
      break;
  }
  return "unspecified";
}

namespace {
template <class T>
MessageTypeInfo info_of() {
  return {T::kTypeName,
          [](std::size_t slots) -> std::unique_ptr<ChannelStorage> {
            return std::make_unique<TypedChannelStorage<T>>(slots);
          },
          [](const void* message) { return hash_message(*static_cast<const T*>(message)); },
          [](const void* message) { return cdr::serialized_size(*static_cast<const T*>(message)); },
          [](const void* message, std::uint8_t* out) {
            cdr::serialize(*static_cast<const T*>(message), out);
          },
          [](std::span<const std::uint8_t> bytes, void* message) {
            cdr::deserialize(bytes, *static_cast<T*>(message));
          },
          [] { return cdr::idl_schema<T>(); },
          [] { return cdr::idl_type_name<T>(); },
          [](const void* message, bool with_sequences) {
            return cdr::flatten(*static_cast<const T*>(message), with_sequences);
          }};
}

template <class... Types>
auto make_table(TypeList<Types...> /*types*/) {
  return std::array<MessageTypeInfo, sizeof...(Types)>{info_of<Types>()...};
}

const auto kTable = make_table(MessageTypes{});
}  // namespace

namespace {
template <class... Types>
std::string idl_of(TypeList<Types...> /*types*/) {
  return cdr::idl_all<Types...>();
}
}  // namespace

std::string message_types_idl() {
  return idl_of(MessageTypes{});
}

std::span<const MessageTypeInfo> message_types() {
  return kTable;
}

const MessageTypeInfo* find_message_type(std::string_view name) {
  for (const auto& info : kTable) {
    if (info.name == name) return &info;
  }
  return nullptr;
}

}  // namespace omniflow
