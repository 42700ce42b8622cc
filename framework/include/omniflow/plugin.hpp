// The plugin contract: everything a plugin author includes, and everything the framework promises.
//
// A plugin is a shared library, loaded with dlopen(RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE), that
// exports exactly one C symbol, `omniflow_plugin_descriptor`, returning a PluginDescriptor. The
// descriptor declares the node's parameters and ports statically, so `omniflow check` and `omniflow
// plugins` work without creating a node. Write one with OMNIFLOW_PLUGIN at the bottom of the
// plugin's source file.
//
// ---------------------------------------------------------------------------------------------
// Node lifecycle (the contract every node obeys and the framework enforces)
//
//   create -> configure -> start -> tick, tick, ... -> stop -> destroy
//
// configure(ConfigureContext&)
//   Called once, on the main thread, before anything runs. Parameters have already been checked
//   against the declaration (type, range, choices) and defaults filled in. Bind every port used
//   here with context.input<T>() / context.output<T>(). Allocate everything the node will need:
//   this is the last point where heap allocation is free. Return Status::error() with a reason
//   to refuse the configuration; the graph then does not start.
// start()
//   Called once, on the main thread, after every node configured successfully. Open devices here.
//   A failure stops the nodes already started (in reverse order) and the run fails.
// tick(const TickContext&)
//   Called at each release: at the node's rate, or when its trigger input receives a message.
//   Never called concurrently with itself or with any other lifecycle method of the same node,
//   but possibly on a different thread from one call to the next (acquire/release ordering is
//   guaranteed between calls). Inputs hold the values visible at the release time; outputs
//   written become visible to readers at the node's logical deadline (docs/scheduler.md).
//   Must not allocate, block, or do I/O in real-time graphs. Returning an error or throwing marks
//   the node failed: the framework stops it, reports it, and (unless the graph says
//   on_failure: continue) stops the graph safely. It never crashes the process.
//   Returning Status::finished(why) ends the run normally once this job's outputs are committed
//   (a mission that reached its last goal); the rest of that instant still runs.
// stop()
//   Called once, on the main thread, if start() succeeded, after the node's last tick has returned:
//   at the end of the run, on Ctrl-C or SIGTERM, or after a failure. Release devices and flush
//   here. Always called before destruction; errors are reported but do not stop other nodes' stop.
// ---------------------------------------------------------------------------------------------
#pragma once

#include <cstdint>
#include <cstring>
#include <map>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

#include "omniflow/messages.hpp"

namespace omniflow {

/// Bumped whenever PluginDescriptor, Node, or the port binding layout changes incompatibly.
inline constexpr std::uint32_t kPluginAbiVersion = 3;
inline constexpr const char* kPluginEntrySymbol = "omniflow_plugin_descriptor";

/// kPath names an existing regular file, kDirectory an existing directory (both relative to the
/// graph file, handed to the node as absolute paths).
enum class ParamType : std::uint32_t {
  kBool = 0,
  kInt = 1,
  kDouble = 2,
  kString = 3,
  kPath = 4,
  kDirectory = 5,
};
enum class PortDirection : std::uint32_t { kInput = 0, kOutput = 1 };

std::string_view to_string(ParamType type);

/// One declared parameter. default_value is the YAML text of the default; nullptr makes the
/// parameter required. min/max apply to int and double. choices ("a|b|c") applies to strings.
struct ParamDecl {
  const char* name;
  ParamType type;
  const char* unit;  ///< SI unit, e.g. "m", "rad/s", "" for dimensionless.
  const char* default_value;
  double min;
  double max;
  const char* choices;
  const char* doc;
};

struct PortDecl {
  const char* name;
  PortDirection direction;
  std::string_view type_name;  ///< A message type's kTypeName.
  bool required;               ///< Inputs only: the graph must connect it.
  const char* doc;
};

class Node;

/// What a plugin's entry point returns. abi_version is read first and nothing else is touched if
/// it differs from the framework's, so the layout after it may change between versions.
struct PluginDescriptor {
  std::uint32_t abi_version;
  std::uint32_t descriptor_size;
  const char* name;
  const char* version;
  const char* description;
  const ParamDecl* params;
  std::size_t param_count;
  const PortDecl* ports;
  std::size_t port_count;
  Node* (*create)();
  void (*destroy)(Node*);
};

/// Success, an error with its reason, or the node's request to end the run (with its reason).
/// Success carries no allocation, so tick() may return it freely.
class [[nodiscard]] Status final {
 public:
  static Status ok() { return Status(); }
  static Status error(std::string message) { return Status(Kind::kError, std::move(message)); }
  /// From tick(): the node's work is done and the run should end normally (section 7 of
  /// docs/scheduler.md). Anywhere else it is treated as success.
  static Status finished(std::string reason) { return Status(Kind::kFinished, std::move(reason)); }
  bool is_ok() const { return kind_ != Kind::kError; }
  bool is_finished() const { return kind_ == Kind::kFinished; }
  const std::string& message() const { return message_; }

 private:
  enum class Kind : std::uint8_t { kOk, kError, kFinished };
  Status() = default;
  Status(Kind kind, std::string message) : message_(std::move(message)), kind_(kind) {}
  std::string message_;
  Kind kind_ = Kind::kOk;
};

using ParamValue = std::variant<bool, std::int64_t, double, std::string>;

/// A node's parameters after validation: every declared parameter is present with its type.
/// A path parameter holds an absolute path to an existing regular file, a directory parameter
/// one to an existing directory.
class Parameters final {
 public:
  Parameters() = default;
  explicit Parameters(std::map<std::string, ParamValue, std::less<>> values)
      : values_(std::move(values)) {}

  bool get_bool(std::string_view name) const { return get<bool>(name); }
  std::int64_t get_int(std::string_view name) const { return get<std::int64_t>(name); }
  double get_double(std::string_view name) const { return get<double>(name); }
  const std::string& get_string(std::string_view name) const { return get<std::string>(name); }
  const std::string& get_path(std::string_view name) const { return get<std::string>(name); }
  const std::map<std::string, ParamValue, std::less<>>& values() const { return values_; }

 private:
  template <class T>
  const T& get(std::string_view name) const {
    auto it = values_.find(name);
    if (it == values_.end()) {
      throw std::invalid_argument("parameter '" + std::string(name) + "' is not declared");
    }
    if (const T* value = std::get_if<T>(&it->second)) return *value;
    throw std::invalid_argument("parameter '" + std::string(name) + "' has another type");
  }
  std::map<std::string, ParamValue, std::less<>> values_;
};

/// Framework-owned state behind an input port. Filled at each release; read-only to the node.
struct InputBinding {
  const void* message = nullptr;  ///< Latest visible message, or nullptr before the first one.
  std::uint64_t sequence = 0;     ///< Count of messages the producer has made visible.
  std::uint64_t last_seen_sequence = 0;
  bool fresh = false;  ///< A message arrived since this node's previous release.
};

/// Framework-owned state behind an output port.
struct OutputBinding {
  void* pending = nullptr;  ///< The slot this release writes into (owned by the channel).
  bool published = false;
};

/// Read side of a port. Reading is zero-copy: get() points into the producer's slot, which stays
/// valid and unchanged until this tick returns.
template <class T>
class Input final {
 public:
  Input() = default;
  explicit Input(const InputBinding* binding) : binding_(binding) {}
  /// The latest message visible at this release, or nullptr if none has arrived yet.
  const T* get() const { return binding_ ? static_cast<const T*>(binding_->message) : nullptr; }
  /// True when a message arrived since the previous release of this node.
  bool fresh() const { return binding_ != nullptr && binding_->fresh; }
  std::uint64_t sequence() const { return binding_ ? binding_->sequence : 0; }

 private:
  const InputBinding* binding_ = nullptr;
};

/// Write side of a port. write() hands out this release's slot; the message becomes visible at
/// the deadline. The slot is reused storage: its previous contents are unspecified (but
/// deterministic), so assign every field. Vectors keep their capacity, so steady-state writes
/// of the same size do not allocate.
template <class T>
class Output final {
 public:
  Output() = default;
  explicit Output(OutputBinding* binding) : binding_(binding) {}
  T& write() {
    binding_->published = true;
    return *static_cast<T*>(binding_->pending);
  }
  void publish(const T& message) { write() = message; }
  explicit operator bool() const { return binding_ != nullptr; }

 private:
  OutputBinding* binding_ = nullptr;
};

/// Given to configure(). Port binding checks the name and the C++ type against the declaration
/// and throws std::invalid_argument on a mismatch (reported as a configure failure).
/// The graph's `dds:` section as a node sees it: the robot's one namespace and domain, for the
/// nodes that talk to DDS themselves (remote_commands), so that nothing repeats them.
struct GraphDdsSettings {
  bool enabled = false;
  std::uint32_t domain_id = 0;
  std::string_view robot_namespace;  ///< "" for none
  std::string_view config_file;      ///< Cyclone XML, absolute; "" for CYCLONEDDS_URI
  int avoid_cpu = -1;  ///< The realtime control loop's CPU: keep DDS threads off it (-1: none)
};

class ConfigureContext {
 public:
  virtual ~ConfigureContext() = default;
  virtual const Parameters& params() const = 0;
  virtual std::string_view node_name() const = 0;
  /// Seed for this node's random generators: a fixed function of the graph seed and node name.
  virtual std::uint64_t seed() const = 0;
  /// Release period in ns, or 0 for a node triggered by an input.
  virtual std::int64_t period_ns() const = 0;
  /// Time from release to the instant outputs become visible, in ns (0 for a synchronous node).
  virtual std::int64_t deadline_ns() const = 0;
  virtual GraphDdsSettings dds() const = 0;

  template <class T>
  Input<T> input(std::string_view port) {
    return Input<T>(bind_input(port, T::kTypeName));
  }
  template <class T>
  Output<T> output(std::string_view port) {
    return Output<T>(bind_output(port, T::kTypeName));
  }
  /// Type-erased binding for framework nodes that handle every message type alike (replay).
  /// Plugins use output<T>().
  OutputBinding* output_binding(std::string_view port, std::string_view type_name) {
    return bind_output(port, type_name);
  }

 protected:
  virtual const InputBinding* bind_input(std::string_view port, std::string_view type) = 0;
  virtual OutputBinding* bind_output(std::string_view port, std::string_view type) = 0;
};

/// Given to tick(). All times are logical nanoseconds since the start of the run.
struct TickContext {
  std::int64_t time_ns;      ///< Release time of this tick.
  std::int64_t period_ns;    ///< 0 for a triggered node.
  std::int64_t deadline_ns;  ///< Outputs become visible at time_ns + deadline_ns.
  std::uint64_t release_index;
};

/// Base of every node; see the lifecycle contract at the top of this file.
class Node {
 public:
  virtual ~Node() = default;
  virtual Status configure(ConfigureContext& context) = 0;
  virtual Status start() { return Status::ok(); }
  virtual Status tick(const TickContext& context) = 0;
  virtual Status stop() { return Status::ok(); }
};

}  // namespace omniflow

extern "C" {
using omniflow_plugin_entry_fn = const omniflow::PluginDescriptor* (*)();
}

/// Defines the plugin's entry point. Use once per plugin library, at namespace scope:
///   OMNIFLOW_PLUGIN(MyNode, "my_node", "1.0.0", "One line on what it does", kParams, kPorts)
/// kParams / kPorts are arrays (or std::span{} for none) of ParamDecl / PortDecl.
#define OMNIFLOW_PLUGIN(NodeClass, plugin_name, plugin_version, plugin_description, param_list, \
                        port_list)                                                              \
  extern "C" __attribute__((visibility("default"))) const ::omniflow::PluginDescriptor*         \
  omniflow_plugin_descriptor() {                                                                \
    static const std::span<const ::omniflow::ParamDecl> params{param_list};                     \
    static const std::span<const ::omniflow::PortDecl> ports{port_list};                        \
    static const ::omniflow::PluginDescriptor descriptor{                                       \
        ::omniflow::kPluginAbiVersion,                                                          \
        sizeof(::omniflow::PluginDescriptor),                                                   \
        plugin_name,                                                                            \
        plugin_version,                                                                         \
        plugin_description,                                                                     \
        params.data(),                                                                          \
        params.size(),                                                                          \
        ports.data(),                                                                           \
        ports.size(),                                                                           \
        []() -> ::omniflow::Node* { return new NodeClass(); },                                  \
        [](::omniflow::Node* node) { delete node; }};                                           \
    return &descriptor;                                                                         \
  }
