// Finding and loading plugin libraries.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "omniflow/diagnostics.hpp"
#include "omniflow/plugin.hpp"

namespace omniflow {

/// A dlopen()ed library, closed when the last owner lets go (it stays mapped: it was opened with
/// RTLD_NODELETE, see plugin_registry.cpp). Nodes keep their library alive.
class SharedLibrary final {
 public:
  explicit SharedLibrary(void* handle) : handle_(handle) {}
  ~SharedLibrary();
  SharedLibrary(const SharedLibrary&) = delete;
  SharedLibrary& operator=(const SharedLibrary&) = delete;
  void* handle() const { return handle_; }

 private:
  void* handle_;
};

struct LoadedPlugin {
  std::filesystem::path file;
  std::shared_ptr<SharedLibrary> library;
  const PluginDescriptor* descriptor = nullptr;

  std::string_view name() const { return descriptor->name; }
  const ParamDecl* find_param(std::string_view name) const;
  const PortDecl* find_port(std::string_view name) const;
  std::vector<std::string> param_names() const;
  std::vector<std::string> port_names(PortDirection direction) const;
};

/// Loads one plugin file and checks its descriptor. On failure returns nullptr and says why in
/// `error`: missing file, unresolved dependency or symbol, no entry point, ABI mismatch, or a
/// malformed descriptor (unknown message type, duplicate port).
std::unique_ptr<LoadedPlugin> load_plugin_file(const std::filesystem::path& file,
                                               std::string& error);

/// The directories searched, in order: the graph's plugin_path, then OMNIFLOW_PLUGIN_PATH
/// (colon-separated), then the build tree's plugin directory, then the install directory.
std::vector<std::filesystem::path> plugin_search_path(
    const std::vector<std::filesystem::path>& graph_plugin_path);

/// Every plugin found on a search path, by name.
class PluginRegistry final {
 public:
  /// Loads every `omniflow_*.so` in the directories. Problems (a file that does not load, two
  /// files with one plugin name) are recorded in problems(), not thrown.
  static PluginRegistry discover(const std::vector<std::filesystem::path>& directories);

  const LoadedPlugin* find(std::string_view name) const;
  std::vector<std::string> names() const;
  const std::vector<std::unique_ptr<LoadedPlugin>>& plugins() const { return plugins_; }
  /// Files that failed to load, and duplicate names: "file: cause".
  const std::vector<std::string>& problems() const { return problems_; }
  const std::vector<std::filesystem::path>& directories() const { return directories_; }
  /// Adds a plugin given by explicit path (a graph may name a .so file directly).
  const LoadedPlugin* add_file(const std::filesystem::path& file, std::string& error);

 private:
  std::vector<std::unique_ptr<LoadedPlugin>> plugins_;
  std::vector<std::string> problems_;
  std::vector<std::filesystem::path> directories_;
};

}  // namespace omniflow
