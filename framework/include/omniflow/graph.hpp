// Graph files: parsing (with a source location for every value), command-line overrides, and
// resolution against the plugins into a graph the scheduler can run. The format is documented in
// docs/graph-file.md.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "omniflow/diagnostics.hpp"
#include "omniflow/message_types.hpp"
#include "omniflow/plugin_registry.hpp"

namespace omniflow {

enum class SchedulerMode { kSimulated, kRealtime };
/// What the scheduler does when a node's job is not finished at its logical deadline.
enum class MissPolicy {
  kSkip,  ///< Readers see no new message; the late result is discarded.
  kHold,  ///< Readers are handed the previous message again, as a fresh one.
  kStop,  ///< The whole graph stops safely.
};
enum class FailurePolicy { kStopGraph, kContinue };

std::string_view to_string(SchedulerMode mode);
std::string_view to_string(MissPolicy policy);

struct SchedulerSettings {
  SchedulerMode mode = SchedulerMode::kSimulated;
  double base_rate_hz = 1000.0;
  double duration_s = 10.0;  ///< 0: until stopped (Ctrl-C, SIGTERM).
  std::uint64_t seed = 0;
  int threads = 1;
  int priority = 80;     ///< SCHED_FIFO priority of the control loop in realtime mode.
  int control_cpu = -1;  ///< Realtime: pin the control loop to this CPU (workers to the others).
  SourceLocation location;
  SourceLocation base_rate_location;
  SourceLocation threads_location;
};

struct ParamSetting {
  YAML::Node value;
  SourceLocation location;      ///< Of the value (in a referenced file, if it came from one).
  SourceLocation key_location;  ///< Of the parameter's name in the graph file.
  std::filesystem::path base_directory;  ///< Relative path parameters resolve against this.
};

struct NodeSpec {
  std::string name;
  SourceLocation location;
  std::string plugin;
  SourceLocation plugin_location;
  std::optional<double> rate_hz;
  SourceLocation rate_location;
  std::string trigger;
  SourceLocation trigger_location;
  std::optional<double> deadline_s;
  SourceLocation deadline_location;
  std::string group;
  MissPolicy on_miss = MissPolicy::kSkip;
  FailurePolicy on_failure = FailurePolicy::kStopGraph;
  /// Stands for the world (hardware or a simulator): replay feeds its outputs from the log.
  bool source = false;
  std::map<std::string, ParamSetting> params;
};

struct PortRef {
  std::string node;
  std::string port;
};

struct ConnectionSpec {
  PortRef from;
  PortRef to;
  bool delay = false;  ///< The reader sees values from before the current instant.
  SourceLocation location;
};

enum class DdsProfile { kRos2, kOmniflow };
enum class DdsReliability { kBestEffort, kReliable };
enum class DdsDurability { kVolatile, kTransientLocal };

/// One channel published on DDS (docs/dds.md). Unset fields take the defaults of the channel's
/// type (omniflow/dds_profile.hpp), decided when the graph is resolved.
struct DdsTopicSpec {
  std::string channel;  ///< "node.port"
  std::string topic;    ///< Relative ROS name under the robot's namespace: "odom", "map"
  std::optional<DdsProfile> profile;
  std::string ros_type;  ///< "nav_msgs/msg/Odometry"; empty: the type's default twin
  double rate_hz = 0.0;  ///< At most this many samples per logical second; 0: every message
  std::optional<DdsReliability> reliability;
  std::optional<DdsDurability> durability;
  int depth = 0;                ///< History keep-last depth; 0: the default (1)
  std::size_t queue_bytes = 0;  ///< Bytes queued between the tick and the publisher; 0: default
  SourceLocation location;
  SourceLocation channel_location;
  SourceLocation topic_location;
  SourceLocation profile_location;
};

/// The graph file's `dds:` section: where the robot's state goes and how remote monitors reach
/// it. Absent: nothing is published.
struct DdsSpec {
  bool enabled = false;
  std::uint32_t domain_id = 0;
  std::string robot_namespace;   ///< "robot1": topics rt/robot1/<topic>; empty: rt/<topic>
  std::filesystem::path config;  ///< Cyclone DDS XML; empty: CYCLONEDDS_URI, else Cyclone's
  double health_rate_hz = 1.0;   ///< NodeHealth of every node on <namespace>/health; 0: off
  /// How long a publisher thread polls its queues instead of sleeping, s (docs/dds.md). 0: it
  /// sleeps whenever they are empty, and each message costs a thread wake-up (tens of us on a
  /// VM). In realtime mode, shorter than the fastest topic's period: a window that opens just
  /// before each tick that should bring a message. Otherwise: after every message, for this long.
  double publisher_spin_s = 0.0;
  std::vector<DdsTopicSpec> publish;
  SourceLocation location;
  SourceLocation namespace_location;
};

/// A graph file as written, before any plugin is consulted.
struct GraphSpec {
  std::filesystem::path file;
  std::vector<std::filesystem::path> plugin_path;  ///< Absolute.
  SchedulerSettings scheduler;
  std::vector<NodeSpec> nodes;
  std::vector<ConnectionSpec> connections;
  DdsSpec dds;
};

/// Parses a graph file. Returns nothing only when the file is unreadable or not YAML; otherwise
/// returns what could be understood and puts every problem in `diagnostics`.
std::optional<GraphSpec> parse_graph_file(const std::filesystem::path& file,
                                          Diagnostics& diagnostics);
/// Same, from text; `file` names it in messages and anchors relative paths.
std::optional<GraphSpec> parse_graph_text(const std::string& text,
                                          const std::filesystem::path& file,
                                          Diagnostics& diagnostics);

/// Applies `node.param=value` or `scheduler.key=value` (value in YAML syntax).
void apply_override(GraphSpec& graph, const std::string& assignment, Diagnostics& diagnostics);

struct ResolvedInput {
  const PortDecl* declaration = nullptr;
  int channel = -1;  ///< -1: not connected.
  bool delayed = false;
};

/// A node ready to instantiate. Times are in base ticks (multiples of the base period).
struct ResolvedNode {
  std::string name;
  std::string plugin_name;
  std::filesystem::path plugin_file;
  std::shared_ptr<SharedLibrary> library;
  const PluginDescriptor* descriptor = nullptr;
  Parameters params;
  std::int64_t period_ticks = 0;  ///< 0: triggered.
  std::int64_t deadline_ticks = 0;
  int trigger_input = -1;  ///< Index into inputs.
  std::string group;
  MissPolicy on_miss = MissPolicy::kSkip;
  FailurePolicy on_failure = FailurePolicy::kStopGraph;
  std::uint64_t seed = 0;
  bool source = false;                ///< Marked `source: true` (see NodeSpec::source).
  std::vector<ResolvedInput> inputs;  ///< Declared inputs, in declaration order.
  std::vector<int> outputs;           ///< Channel of each declared output, in declaration order.
  std::vector<const PortDecl*> output_declarations;

  bool is_synchronous() const { return deadline_ticks == 0; }
};

struct ChannelReader {
  int node = -1;
  int input = -1;
};

/// One output port and everything that reads it.
struct ResolvedChannel {
  int producer = -1;
  std::string port;
  const MessageTypeInfo* type = nullptr;
  std::vector<ChannelReader> readers;
};

/// A DdsTopicSpec with its defaults applied and its channel found.
struct ResolvedDdsTopic {
  int channel = -1;
  std::string topic;  ///< Full DDS topic name: "rt/robot1/odom"
  DdsProfile profile = DdsProfile::kOmniflow;
  std::string ros_type;  ///< "nav_msgs/msg/Odometry" in the ROS 2 profile, else empty
  std::int64_t min_interval_ns = 0;
  DdsReliability reliability = DdsReliability::kBestEffort;
  DdsDurability durability = DdsDurability::kVolatile;
  int depth = 1;
  std::size_t queue_bytes = 0;
};

/// A checked graph. nodes are in execution order: the order nodes released at one instant run.
struct ResolvedGraph {
  GraphSpec spec;
  std::vector<ResolvedNode> nodes;
  std::vector<ResolvedChannel> channels;
  std::int64_t base_period_ns = 0;
  std::int64_t duration_ticks = 0;           ///< 0: unlimited.
  std::vector<ResolvedDdsTopic> dds_topics;  ///< In the order of spec.dds.publish.

  std::string channel_name(int channel) const;  ///< "node.port"
  int find_node(std::string_view name) const;
};

/// Checks the graph against the plugins and builds the runnable form. Reports every problem;
/// returns nothing if there was any error.
std::optional<ResolvedGraph> resolve_graph(const GraphSpec& graph, PluginRegistry& registry,
                                           Diagnostics& diagnostics);

/// Parse, apply overrides, discover plugins, resolve: what `check`, `run` and `graph` share.
struct LoadedGraph {
  std::unique_ptr<PluginRegistry> registry;
  std::optional<ResolvedGraph> graph;
};
LoadedGraph load_graph(const std::filesystem::path& file, const std::vector<std::string>& overrides,
                       Diagnostics& diagnostics);

/// The graph in Graphviz dot form.
std::string to_dot(const ResolvedGraph& graph);

}  // namespace omniflow
