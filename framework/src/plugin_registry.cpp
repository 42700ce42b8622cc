#include "omniflow/plugin_registry.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>
#include <set>
#include <system_error>

#include <fmt/format.h>

#include "omniflow/message_types.hpp"

#ifndef OMNIFLOW_BUILD_PLUGIN_DIR
#define OMNIFLOW_BUILD_PLUGIN_DIR ""
#endif
#ifndef OMNIFLOW_INSTALL_PLUGIN_DIR
#define OMNIFLOW_INSTALL_PLUGIN_DIR ""
#endif

namespace omniflow {

SharedLibrary::~SharedLibrary() {
  if (handle_ != nullptr) dlclose(handle_);
}

const ParamDecl* LoadedPlugin::find_param(std::string_view name) const {
  for (std::size_t i = 0; i < descriptor->param_count; ++i) {
    if (name == descriptor->params[i].name) return &descriptor->params[i];
  }
  return nullptr;
}

const PortDecl* LoadedPlugin::find_port(std::string_view name) const {
  for (std::size_t i = 0; i < descriptor->port_count; ++i) {
    if (name == descriptor->ports[i].name) return &descriptor->ports[i];
  }
  return nullptr;
}

std::vector<std::string> LoadedPlugin::param_names() const {
  std::vector<std::string> names;
  for (std::size_t i = 0; i < descriptor->param_count; ++i) {
    names.emplace_back(descriptor->params[i].name);
  }
  return names;
}

std::vector<std::string> LoadedPlugin::port_names(PortDirection direction) const {
  std::vector<std::string> names;
  for (std::size_t i = 0; i < descriptor->port_count; ++i) {
    if (descriptor->ports[i].direction == direction) names.emplace_back(descriptor->ports[i].name);
  }
  return names;
}

namespace {
std::string check_descriptor(const PluginDescriptor& d) {
  if (d.descriptor_size != sizeof(PluginDescriptor)) {
    return fmt::format("descriptor size {} bytes, framework expects {} (rebuild the plugin)",
                       d.descriptor_size, sizeof(PluginDescriptor));
  }
  if (d.name == nullptr || *d.name == '\0') return "descriptor has no plugin name";
  if (d.create == nullptr || d.destroy == nullptr) return "descriptor has no node factory";
  std::set<std::string_view> seen;
  for (std::size_t i = 0; i < d.port_count; ++i) {
    const PortDecl& port = d.ports[i];
    if (!seen.insert(port.name).second) return fmt::format("port '{}' declared twice", port.name);
    if (find_message_type(port.type_name) == nullptr) {
      return fmt::format("port '{}' has unknown message type '{}'", port.name, port.type_name);
    }
  }
  for (std::size_t i = 0; i < d.param_count; ++i) {
    if (!seen.insert(d.params[i].name).second) {
      return fmt::format("parameter '{}' declared twice (or shares a port's name)",
                         d.params[i].name);
    }
    if (static_cast<std::uint32_t>(d.params[i].type) >
        static_cast<std::uint32_t>(ParamType::kDirectory)) {
      return fmt::format("parameter '{}' has unknown type {}", d.params[i].name,
                         static_cast<std::uint32_t>(d.params[i].type));
    }
  }
  return {};
}
}  // namespace

std::unique_ptr<LoadedPlugin> load_plugin_file(const std::filesystem::path& file,
                                               std::string& error) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) {
    error = fmt::format("{}: no such plugin file", file.string());
    return nullptr;
  }
  dlerror();
  // RTLD_NODELETE: a plugin stays mapped after its last dlclose. Plugins link libraries (OpenCV)
  // with thread-local state and thread pools that do not survive being unloaded and loaded
  // again, and LeakSanitizer's exit scan crashed on the stale thread-local blocks they left.
  void* handle = dlopen(file.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
  if (handle == nullptr) {
    const char* reason = dlerror();
    // dlerror names the missing library or symbol; say which kind of failure it is first.
    std::string text = reason != nullptr ? reason : "unknown dlopen error";
    const char* kind = text.find("undefined symbol") != std::string::npos ? "unresolved symbol"
                       : text.find("cannot open shared object") != std::string::npos
                           ? "unresolved dependency"
                           : "cannot load";
    error = fmt::format("{}: {}: {}", file.string(), kind, text);
    return nullptr;
  }
  auto library = std::make_shared<SharedLibrary>(handle);
  dlerror();
  void* symbol = dlsym(handle, kPluginEntrySymbol);
  if (symbol == nullptr) {
    error = fmt::format("{}: no entry point '{}' (is OMNIFLOW_PLUGIN missing?)", file.string(),
                        kPluginEntrySymbol);
    return nullptr;
  }
  auto entry = reinterpret_cast<omniflow_plugin_entry_fn>(symbol);
  const PluginDescriptor* descriptor = entry();
  if (descriptor == nullptr) {
    error = fmt::format("{}: entry point returned no descriptor", file.string());
    return nullptr;
  }
  if (descriptor->abi_version != kPluginAbiVersion) {
    error = fmt::format("{}: plugin ABI version {}, this framework expects {} (rebuild the plugin)",
                        file.string(), descriptor->abi_version, kPluginAbiVersion);
    return nullptr;
  }
  if (std::string problem = check_descriptor(*descriptor); !problem.empty()) {
    error = fmt::format("{}: {}", file.string(), problem);
    return nullptr;
  }
  auto plugin = std::make_unique<LoadedPlugin>();
  plugin->file = std::filesystem::weakly_canonical(file, ec);
  plugin->library = std::move(library);
  plugin->descriptor = descriptor;
  return plugin;
}

std::vector<std::filesystem::path> plugin_search_path(
    const std::vector<std::filesystem::path>& graph_plugin_path) {
  std::vector<std::filesystem::path> path = graph_plugin_path;
  if (const char* env = std::getenv("OMNIFLOW_PLUGIN_PATH"); env != nullptr) {
    std::string_view rest(env);
    while (!rest.empty()) {
      const auto colon = rest.find(':');
      const auto entry = rest.substr(0, colon);
      if (!entry.empty()) path.emplace_back(entry);
      if (colon == std::string_view::npos) break;
      rest.remove_prefix(colon + 1);
    }
  }
  for (const char* dir : {OMNIFLOW_BUILD_PLUGIN_DIR, OMNIFLOW_INSTALL_PLUGIN_DIR}) {
    if (*dir != '\0') path.emplace_back(dir);
  }
  return path;
}

const LoadedPlugin* PluginRegistry::add_file(const std::filesystem::path& file,
                                             std::string& error) {
  auto plugin = load_plugin_file(file, error);
  if (!plugin) return nullptr;
  if (const LoadedPlugin* existing = find(plugin->name())) {
    if (existing->file == plugin->file) return existing;
    error = fmt::format("two plugins named '{}': {} and {}", plugin->name(),
                        existing->file.string(), plugin->file.string());
    return nullptr;
  }
  plugins_.push_back(std::move(plugin));
  return plugins_.back().get();
}

PluginRegistry PluginRegistry::discover(const std::vector<std::filesystem::path>& directories) {
  PluginRegistry registry;
  std::set<std::filesystem::path> visited;
  for (const auto& directory : directories) {
    std::error_code ec;
    const auto canonical = std::filesystem::weakly_canonical(directory, ec);
    if (!std::filesystem::is_directory(canonical, ec) || !visited.insert(canonical).second) {
      continue;
    }
    registry.directories_.push_back(canonical);
    // Sorted so that which of two duplicates is reported first does not depend on readdir order.
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(canonical, ec)) {
      const auto name = entry.path().filename().string();
      if (name.starts_with("omniflow_") && entry.path().extension() == ".so") {
        files.push_back(entry.path());
      }
    }
    std::sort(files.begin(), files.end());
    for (const auto& file : files) {
      std::string error;
      if (registry.add_file(file, error) == nullptr) registry.problems_.push_back(error);
    }
  }
  return registry;
}

const LoadedPlugin* PluginRegistry::find(std::string_view name) const {
  for (const auto& plugin : plugins_) {
    if (plugin->name() == name) return plugin.get();
  }
  return nullptr;
}

std::vector<std::string> PluginRegistry::names() const {
  std::vector<std::string> names;
  for (const auto& plugin : plugins_)
    names.emplace_back(plugin->name());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace omniflow
