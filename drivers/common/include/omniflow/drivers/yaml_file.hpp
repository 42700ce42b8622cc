// YAML files with errors that name the file, the line and the cause. Used by every loader in
// drivers/ and by the plugins that read configuration files of their own.
#pragma once

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "omniflow/yaml_text.hpp"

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
/// Text that yaml-cpp mishandles (NUL bytes, CR-only line ends, absurd nesting) is refused
/// first, with its line and column; so are a second document and aliases that expand absurdly.
inline YAML::Node load_yaml_file(const std::filesystem::path& file, const char* what) {
  std::error_code error;
  const auto status = std::filesystem::status(file, error);
  if (!std::filesystem::exists(status)) {
    throw std::runtime_error(fmt::format("{}: no such {} file", file.string(), what));
  }
  if (!std::filesystem::is_regular_file(status)) {
    throw std::runtime_error(fmt::format(
        "{}: is {}, not a {} file", file.string(),
        std::filesystem::is_directory(status) ? "a directory" : "not a regular file", what));
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    throw std::runtime_error(
        fmt::format("{}: cannot open the {} file: {}", file.string(), what, std::strerror(errno)));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  const std::string description = fmt::format("the {} file", what);
  if (const auto problem = yaml_text_problem(text, description.c_str())) {
    throw std::runtime_error(fmt::format("{}:{}:{}: {}", file.string(), problem->line,
                                         problem->column, problem->message));
  }
  try {
    const YamlDocument document = load_one_yaml_document(text);
    if (document.next_document) {
      throw std::runtime_error(fmt::format(
          "{}:{}:{}: {} holds more than one YAML document (the next starts here: after a "
          "'---', or with text that follows the end of the first)",
          file.string(), document.next_document->line + 1, document.next_document->column + 1,
          description));
    }
    if (const auto problem = yaml_expansion_problem(document.root, description.c_str()))
      throw std::runtime_error(fmt::format("{}: {}", file.string(), *problem));
    return document.root;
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
