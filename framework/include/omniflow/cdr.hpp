// CDR serialisation and OMG IDL schemas of the message types, both derived from each type's
// visit() field list, so the recorder, the log reader and (next) DDS share one definition.
//
// Encoding: plain CDR (XCDR1), little endian, behind the 4-byte encapsulation header
// {0x00, 0x01, 0x00, 0x00} (CDR_LE), as ROS 2 and Cyclone DDS write it: each primitive aligned
// to its own size from the first byte after the header; a sequence is a uint32 count then its
// elements; an array is its elements. Enums travel as their uint8 underlying value (declared
// uint8 in the IDL), so the wire size is the C++ size.
#pragma once

#include <array>
#include <cstdint>
#include <cstring>
#include <set>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace omniflow::cdr {

inline constexpr std::array<std::uint8_t, 4> kEncapsulation{0x00, 0x01, 0x00, 0x00};

namespace detail {

template <class T>
struct IsArray : std::false_type {};
template <class T, std::size_t N>
struct IsArray<std::array<T, N>> : std::true_type {};
template <class T>
struct IsVector : std::false_type {};
template <class T>
struct IsVector<std::vector<T>> : std::true_type {};

template <class T>
inline constexpr bool kIsString = std::is_same_v<T, std::string>;

template <class T>
using Wire = std::conditional_t<std::is_enum_v<T>, std::underlying_type<T>, std::type_identity<T>>;
template <class T>
using WireType = typename Wire<T>::type;

template <class T>
concept Visitable = requires(const T& value) {
  value.visit([](std::string_view, const auto&) {});
};

/// Walks a message in CDR order, calling primitive(wire_alignment, pointer, size) for each run
/// of bytes. Shared by the sizer, the writer and the reader, so the three cannot disagree.
template <class Sink, class T>
void walk(Sink& sink, const T& value) {
  if constexpr (std::is_arithmetic_v<T> || std::is_enum_v<T>) {
    sink.primitive(sizeof(WireType<T>), &value, sizeof(T));
  } else if constexpr (kIsString<T>) {
    sink.string(value);
  } else if constexpr (Visitable<T>) {
    value.visit([&](std::string_view, const auto& field) { walk(sink, field); });
  } else if constexpr (IsArray<T>::value) {
    for (const auto& element : value)
      walk(sink, element);
  } else if constexpr (IsVector<T>::value) {
    using Element = typename T::value_type;
    sink.sequence_length(value);
    if constexpr (std::is_arithmetic_v<Element>) {
      sink.bulk(sizeof(Element), value.data(), value.size() * sizeof(Element));
    } else {
      for (const auto& element : value)
        walk(sink, element);
    }
  } else {
    static_assert(sizeof(T) == 0, "field type has no CDR mapping");
  }
}

inline std::size_t align(std::size_t offset, std::size_t alignment) {
  return (offset + alignment - 1) / alignment * alignment;
}

struct Sizer {
  std::size_t offset = 0;
  void primitive(std::size_t alignment, const void*, std::size_t size) {
    offset = align(offset, alignment) + size;
  }
  void bulk(std::size_t alignment, const void*, std::size_t size) {
    if (size > 0) offset = align(offset, alignment) + size;
  }
  template <class V>
  void sequence_length(const V&) {
    offset = align(offset, 4) + 4;
  }
  void string(const std::string& text) { offset = align(offset, 4) + 4 + text.size() + 1; }
};

struct Writer {
  std::uint8_t* out;  ///< Just after the encapsulation header.
  std::size_t offset = 0;
  void pad_to(std::size_t alignment) {
    const std::size_t aligned = align(offset, alignment);
    std::memset(out + offset, 0, aligned - offset);
    offset = aligned;
  }
  void primitive(std::size_t alignment, const void* data, std::size_t size) {
    pad_to(alignment);
    std::memcpy(out + offset, data, size);
    offset += size;
  }
  void bulk(std::size_t alignment, const void* data, std::size_t size) {
    if (size == 0) return;
    primitive(alignment, data, size);
  }
  template <class V>
  void sequence_length(const V& vector) {
    const auto count = static_cast<std::uint32_t>(vector.size());
    primitive(4, &count, 4);
  }
  /// CDR string: its length counting the terminating NUL, the characters, the NUL.
  void string(const std::string& text) {
    const auto length = static_cast<std::uint32_t>(text.size() + 1);
    primitive(4, &length, 4);
    std::memcpy(out + offset, text.c_str(), text.size() + 1);
    offset += text.size() + 1;
  }
};

/// Reads into the fields that walk() hands out as const: the message itself is not const (the
/// caller owns it), so writing through them is well defined.
struct Reader {
  std::span<const std::uint8_t> in;  ///< Just after the encapsulation header.
  std::size_t offset = 0;
  void take(std::size_t alignment, void* data, std::size_t size) {
    offset = align(offset, alignment);
    if (offset + size > in.size() || offset + size < offset) {
      throw std::runtime_error("CDR data ends inside a field (" + std::to_string(in.size()) +
                               " bytes)");
    }
    std::memcpy(data, in.data() + offset, size);
    offset += size;
  }
  void primitive(std::size_t alignment, const void* field, std::size_t size) {
    take(alignment, const_cast<void*>(field), size);
  }
  void bulk(std::size_t alignment, const void* field, std::size_t size) {
    if (size > 0) take(alignment, const_cast<void*>(field), size);
  }
  template <class V>
  void sequence_length(const V& vector) {
    std::uint32_t count = 0;
    take(4, &count, 4);
    if (count > in.size()) {  // every element takes at least a byte: a corrupt count
      throw std::runtime_error("CDR sequence of " + std::to_string(count) +
                               " elements is longer than the data");
    }
    const_cast<V&>(vector).resize(count);
  }
  void string(const std::string& text) {
    std::uint32_t length = 0;
    take(4, &length, 4);
    if (length == 0 || length > in.size() - offset) {
      throw std::runtime_error("CDR string of " + std::to_string(length) +
                               " bytes does not fit the data (or lacks its NUL)");
    }
    if (in[offset + length - 1] != 0) throw std::runtime_error("CDR string without its NUL");
    const_cast<std::string&>(text).assign(reinterpret_cast<const char*>(in.data() + offset),
                                          length - 1);
    offset += length;
  }
};

}  // namespace detail

/// Bytes serialize() writes, encapsulation header included.
template <class T>
std::size_t serialized_size(const T& message) {
  detail::Sizer sizer;
  detail::walk(sizer, message);
  return kEncapsulation.size() + sizer.offset;
}

/// Writes the message into out[0, serialized_size(message)). No allocation.
template <class T>
void serialize(const T& message, std::uint8_t* out) {
  std::memcpy(out, kEncapsulation.data(), kEncapsulation.size());
  detail::Writer writer{out + kEncapsulation.size()};
  detail::walk(writer, message);
}

template <class T>
std::vector<std::uint8_t> serialize(const T& message) {
  std::vector<std::uint8_t> bytes(serialized_size(message));
  serialize(message, bytes.data());
  return bytes;
}

/// Reads a message written by serialize(). Throws std::runtime_error on a wrong header or data
/// that ends early; trailing bytes beyond the message are an error too (a schema mismatch).
template <class T>
void deserialize(std::span<const std::uint8_t> bytes, T& message) {
  if (bytes.size() < kEncapsulation.size() ||
      !std::equal(kEncapsulation.begin(), kEncapsulation.end(), bytes.begin())) {
    throw std::runtime_error("not little-endian CDR (encapsulation header 00 01 00 00 expected)");
  }
  detail::Reader reader{bytes.subspan(kEncapsulation.size())};
  detail::walk(reader, message);
  // Writers may pad the end to an 8-byte boundary; more than that is not this type.
  if (reader.in.size() - reader.offset >= 8) {
    throw std::runtime_error("CDR data has " + std::to_string(reader.in.size() - reader.offset) +
                             " bytes more than the message");
  }
}

namespace detail {

template <class T>
std::string_view idl_name() {
  if constexpr (requires { T::kTypeName; }) {
    const std::string_view name = T::kTypeName;
    return name.substr(name.rfind('.') + 1);
  } else {
    return T::kIdlName;
  }
}

template <class T>
std::string idl_primitive() {
  using W = WireType<T>;
  if constexpr (std::is_same_v<W, double>) return "double";
  if constexpr (std::is_same_v<W, float>) return "float";
  if constexpr (std::is_same_v<W, bool>) return "boolean";
  if constexpr (std::is_same_v<W, char>) return "char";
  if constexpr (std::is_integral_v<W>) {
    return std::string(std::is_signed_v<W> ? "int" : "uint") + std::to_string(8 * sizeof(W));
  }
}

class IdlWriter {
 public:
  template <class T>
  void add_struct() {
    const std::string name(idl_name<T>());
    if (!written_.insert(name).second) return;
    std::string body;
    const T example{};
    example.visit([&](std::string_view field, const auto& value) {
      body +=
          "    " + declaration<std::remove_cvref_t<decltype(value)>>(std::string(field)) + ";\n";
    });
    text_ += "  struct " + name + " {\n" + body + "  };\n";
  }
  const std::string& text() const { return text_; }

 private:
  template <class F>
  std::string type_of() {
    if constexpr (std::is_arithmetic_v<F> || std::is_enum_v<F>) {
      return idl_primitive<F>();
    } else if constexpr (kIsString<F>) {
      return "string";
    } else if constexpr (Visitable<F>) {
      add_struct<F>();  // nested types come first in the text
      return std::string(idl_name<F>());
    } else if constexpr (IsVector<F>::value) {
      return "sequence<" + type_of<typename F::value_type>() + ">";
    } else {
      static_assert(sizeof(F) == 0, "field type has no IDL mapping");
    }
  }
  template <class F>
  std::string declaration(const std::string& field) {
    if constexpr (IsArray<F>::value) {
      return type_of<typename F::value_type>() + " " + field + "[" +
             std::to_string(std::tuple_size_v<F>) + "]";
    } else {
      return type_of<F>() + " " + field;
    }
  }
  std::set<std::string> written_;
  std::string text_;
};

}  // namespace detail

/// The OMG IDL of T and every struct it uses, in module omniflow, nested types first: the
/// schema of a recorded channel (MCAP schema encoding "omgidl", message encoding "cdr").
template <class T>
std::string idl_schema() {
  detail::IdlWriter writer;
  writer.add_struct<T>();
  return "// Generated from framework/include/omniflow/messages.hpp (visit() field lists).\n"
         "module omniflow {\n" +
         writer.text() + "};\n";
}

/// One leaf field of a message: its path ("header.stamp_ns", "position_m[2]",
/// "waypoints[3].x_m") and its value.
struct Leaf {
  std::string path;
  double value = 0.0;
};

namespace detail {
template <class T>
void flatten(const T& value, const std::string& path, bool with_sequences, std::vector<Leaf>& out) {
  if constexpr (std::is_arithmetic_v<T> || std::is_enum_v<T>) {
    out.push_back({path, static_cast<double>(static_cast<WireType<T>>(value))});
  } else if constexpr (Visitable<T>) {
    value.visit([&](std::string_view field, const auto& member) {
      flatten(member, path.empty() ? std::string(field) : path + "." + std::string(field),
              with_sequences, out);
    });
  } else if constexpr (IsArray<T>::value) {
    for (std::size_t k = 0; k < value.size(); ++k)
      flatten(value[k], path + "[" + std::to_string(k) + "]", with_sequences, out);
  } else if constexpr (IsVector<T>::value) {
    out.push_back({path + ".size", static_cast<double>(value.size())});
    if (!with_sequences) return;
    for (std::size_t k = 0; k < value.size(); ++k)
      flatten(value[k], path + "[" + std::to_string(k) + "]", with_sequences, out);
  }
}
}  // namespace detail

/// Every leaf of the message in field order. Sequences appear as their size and, with
/// `with_sequences`, element by element.
template <class T>
std::vector<Leaf> flatten(const T& message, bool with_sequences) {
  std::vector<Leaf> leaves;
  detail::flatten(message, "", with_sequences, leaves);
  return leaves;
}

/// The IDL of every type in the list, in one module: the file DDS tools (idlc) compile.
template <class... Types>
std::string idl_all() {
  detail::IdlWriter writer;
  (writer.add_struct<Types>(), ...);
  return "// Generated from framework/include/omniflow/messages.hpp (visit() field lists) by\n"
         "// `omniflow idl`; tests/test_recording.cpp checks this copy is current.\n"
         "module omniflow {\n" +
         writer.text() + "};\n";
}

/// The schema name a tool resolves in that IDL: "omniflow::PlanarPose".
template <class T>
std::string idl_type_name() {
  return "omniflow::" + std::string(detail::idl_name<T>());
}

}  // namespace omniflow::cdr
