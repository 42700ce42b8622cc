// ROS 2's type hash (REP 2011, "RIHS01"), from the C++ mirrors of ros2_messages.hpp: what ROS 2
// Iron and later put in every endpoint's USER_DATA as `typehash=RIHS01_<hex>;` and check when
// they match a topic.
//
// The hash is SHA-256 over a JSON description of the type and every type it refers to (sorted by
// name), as rosidl_generator_type_description writes it (Python's json.dumps with separators
// ", " and ": "): {"type_description": {"type_name": "pkg/msg/Name", "fields": [{"name": ...,
// "type": {"type_id": N, "capacity": N, "string_capacity": 0, "nested_type_name": "..."}}]},
// "referenced_type_descriptions": [...]}. Field type ids are type_description_interfaces'
// FieldType constants: a fixed array adds 48 and an unbounded sequence 144 to its element's.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "omniflow/cdr.hpp"

namespace omniflow::dds {

struct FieldDescription {
  std::string name;
  int type_id = 0;
  std::uint64_t capacity = 0;
  std::string nested_type_name;
};

/// Every type a message refers to, by ROS 2 name ("geometry_msgs/msg/Pose"), with its fields.
using TypeDescriptions = std::map<std::string, std::vector<FieldDescription>>;

/// "pkg::msg::dds_::Name_" -> "pkg/msg/Name".
std::string ros_name_of_idl(std::string_view idl_name);

namespace detail {
template <class T>
using Array = cdr::detail::IsArray<T>;
template <class T>
using Sequence = cdr::detail::IsVector<T>;

template <class T>
void describe(TypeDescriptions& out);

/// FieldType of an element: {type_id, nested type name}.
template <class T>
std::pair<int, std::string> element_type(TypeDescriptions& out) {
  if constexpr (std::is_same_v<T, bool>)
    return {15, ""};
  else if constexpr (std::is_same_v<T, std::int8_t>)
    return {2, ""};
  else if constexpr (std::is_same_v<T, std::uint8_t>)
    return {3, ""};
  else if constexpr (std::is_same_v<T, std::int16_t>)
    return {4, ""};
  else if constexpr (std::is_same_v<T, std::uint16_t>)
    return {5, ""};
  else if constexpr (std::is_same_v<T, std::int32_t>)
    return {6, ""};
  else if constexpr (std::is_same_v<T, std::uint32_t>)
    return {7, ""};
  else if constexpr (std::is_same_v<T, std::int64_t>)
    return {8, ""};
  else if constexpr (std::is_same_v<T, std::uint64_t>)
    return {9, ""};
  else if constexpr (std::is_same_v<T, float>)
    return {10, ""};
  else if constexpr (std::is_same_v<T, double>)
    return {11, ""};
  else if constexpr (std::is_same_v<T, std::string>)
    return {17, ""};
  else {
    describe<T>(out);
    return {1, ros_name_of_idl(T::kIdlName)};
  }
}

template <class T>
void describe(TypeDescriptions& out) {
  const std::string name = ros_name_of_idl(T::kIdlName);
  if (out.count(name) > 0) return;
  std::vector<FieldDescription> fields;
  const T example{};
  example.visit([&](std::string_view field, const auto& value) {
    using F = std::remove_cvref_t<decltype(value)>;
    FieldDescription d;
    d.name = std::string(field);
    if constexpr (Array<F>::value) {
      auto [id, nested] = element_type<typename F::value_type>(out);
      d.type_id = id + 48;
      d.capacity = std::tuple_size_v<F>;
      d.nested_type_name = nested;
    } else if constexpr (Sequence<F>::value) {
      auto [id, nested] = element_type<typename F::value_type>(out);
      d.type_id = id + 144;
      d.nested_type_name = nested;
    } else {
      auto [id, nested] = element_type<F>(out);
      d.type_id = id;
      d.nested_type_name = nested;
    }
    fields.push_back(std::move(d));
  });
  out[name] = std::move(fields);
}
}  // namespace detail

/// The JSON the hash is taken over (for tests and for reading).
std::string type_description_json(const std::string& type_name, const TypeDescriptions& all);
/// "RIHS01_" and the SHA-256 of type_description_json, in lowercase hex.
std::string rihs01(const std::string& type_name, const TypeDescriptions& all);

/// The RIHS01 hash of a ROS 2 mirror type T.
template <class T>
std::string ros2_type_hash() {
  TypeDescriptions all;
  detail::describe<T>(all);
  return rihs01(ros_name_of_idl(T::kIdlName), all);
}

/// The hash of a ROS 2 type omniflow publishes or reads, by DDS name; "" for other types.
std::string ros2_type_hash_of(std::string_view dds_type_name);

}  // namespace omniflow::dds
