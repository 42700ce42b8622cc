// YAML files with errors that name the file, the line and the cause. Used by every loader in
// drivers/ and by the plugins that read configuration files of their own.
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

namespace omniflow::drivers {

/// Throws std::runtime_error "file:line:column: cause" (or "file: cause" for a node without a
/// position).
[[noreturn]] inline void fail_at(const std::filesystem::path& file, const YAML::Node& node,
                                 const std::string& cause) {
  const YAML::Mark mark = node.Mark();
  if (mark.line >= 0) {
    throw std::runtime_error(
        fmt::format("{}:{}:{}: {}", file.string(), mark.line + 1, mark.column + 1, cause));
  }
  throw std::runtime_error(fmt::format("{}: {}", file.string(), cause));
}

/// Parses `file` as one YAML document; `what` names it in the error ("camera calibration").
inline YAML::Node load_yaml_file(const std::filesystem::path& file, const char* what) {
  std::error_code error;
  if (std::filesystem::is_directory(file, error)) {
    throw std::runtime_error(fmt::format("{}: is a directory, not a {} file", file.string(), what));
  }
  try {
    return YAML::LoadFile(file.string());
  } catch (const YAML::BadFile&) {
    throw std::runtime_error(
        fmt::format("{}: cannot open the {} file ({})", file.string(), what,
                    std::filesystem::exists(file, error) ? "permission denied?" : "no such file"));
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(
        fmt::format("{}:{}:{}: {}", file.string(), e.mark.line + 1, e.mark.column + 1, e.msg));
  }
}

/// `root[key]` as T; a missing key takes `fallback`, or is an error when there is none.
template <class T>
T read_key(const std::filesystem::path& file, const YAML::Node& root, const char* key,
           std::optional<T> fallback = std::nullopt) {
  const YAML::Node node = root[key];
  if (!node) {
    if (fallback) return *fallback;
    fail_at(file, root, fmt::format("missing key '{}'", key));
  }
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    fail_at(file, node, fmt::format("'{}' has the wrong type", key));
  }
}

}  // namespace omniflow::drivers
