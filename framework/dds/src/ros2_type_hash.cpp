#include "omniflow/dds/ros2_type_hash.hpp"

#include <openssl/evp.h>

#include <fmt/format.h>

#include "omniflow/dds/dds.hpp"
#include "omniflow/dds/ros2_messages.hpp"

namespace omniflow::dds {
namespace {

std::string json_fields(const std::vector<FieldDescription>& fields) {
  std::string out = "[";
  for (std::size_t k = 0; k < fields.size(); ++k) {
    const FieldDescription& f = fields[k];
    out += fmt::format(
        "{}{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, "
        "\"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
        k > 0 ? ", " : "", f.name, f.type_id, f.capacity, f.nested_type_name);
  }
  return out + "]";
}

}  // namespace

std::string ros_name_of_idl(std::string_view idl_name) {
  return ros_type_of_dds_name(idl_name);
}

std::string type_description_json(const std::string& type_name, const TypeDescriptions& all) {
  std::string referenced;
  for (const auto& [name, fields] : all) {  // std::map: sorted by name, as rosidl sorts them
    if (name == type_name) continue;
    referenced += fmt::format("{}{{\"type_name\": \"{}\", \"fields\": {}}}",
                              referenced.empty() ? "" : ", ", name, json_fields(fields));
  }
  return fmt::format(
      "{{\"type_description\": {{\"type_name\": \"{}\", \"fields\": {}}}, "
      "\"referenced_type_descriptions\": [{}]}}",
      type_name, json_fields(all.at(type_name)), referenced);
}

std::string rihs01(const std::string& type_name, const TypeDescriptions& all) {
  const std::string json = type_description_json(type_name, all);
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(json.data(), json.size(), digest, &length, EVP_sha256(), nullptr) != 1) {
    throw DdsError("SHA-256 failed (OpenSSL)");
  }
  std::string hex = "RIHS01_";
  for (unsigned int k = 0; k < length; ++k)
    hex += fmt::format("{:02x}", digest[k]);
  return hex;
}

std::string ros2_type_hash_of(std::string_view dds_type_name) {
  static const std::map<std::string, std::string, std::less<>> table = [] {
    std::map<std::string, std::string, std::less<>> out;
    auto add = [&]<class T>() { out.emplace(std::string(T::kIdlName), ros2_type_hash<T>()); };
    add.template operator()<ros2::PoseStamped>();
    add.template operator()<ros2::PoseWithCovarianceStamped>();
    add.template operator()<ros2::Odometry>();
    add.template operator()<ros2::OccupancyGrid>();
    add.template operator()<ros2::Path>();
    add.template operator()<ros2::Image>();
    add.template operator()<ros2::JointState>();
    return out;
  }();
  const auto it = table.find(dds_type_name);
  return it == table.end() ? std::string() : it->second;
}

}  // namespace omniflow::dds
