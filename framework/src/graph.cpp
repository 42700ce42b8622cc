#include "omniflow/graph.hpp"

#include "omniflow/dds_profile.hpp"
#include "omniflow/yaml_text.hpp"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <yaml-cpp/depthguard.h>

namespace omniflow {

std::string_view to_string(SchedulerMode mode) {
  return mode == SchedulerMode::kRealtime ? "realtime" : "simulated";
}

std::string_view to_string(MissPolicy policy) {
  switch (policy) {
    case MissPolicy::kHold:
      return "hold";
    case MissPolicy::kStop:
      return "stop";
    case MissPolicy::kSkip:
      break;
  }
  return "skip";
}

std::string_view to_string(ParamType type) {
  switch (type) {
    case ParamType::kBool:
      return "bool";
    case ParamType::kInt:
      return "int";
    case ParamType::kDouble:
      return "double";
    case ParamType::kString:
      return "string";
    case ParamType::kPath:
      return "path";
    case ParamType::kDirectory:
      return "directory";
  }
  return "?";
}

namespace {

constexpr int kFormatVersion = 1;
/// The longest logical run: int64 nanoseconds hold 292 years; 1e9 s leaves room for any base rate.
constexpr double kMaxDurationS = 1e9;
class Parser final {
 public:
  Parser(std::filesystem::path file, Diagnostics& diagnostics)
      : file_(std::move(file)), diagnostics_(diagnostics) {}

  SourceLocation where(const YAML::Node& node) const { return where(node, file_); }
  static SourceLocation where(const YAML::Node& node, const std::filesystem::path& file) {
    const YAML::Mark mark = node.Mark();
    if (mark.line < 0) return {file.string(), 0, 0};
    return {file.string(), mark.line + 1, mark.column + 1};
  }

  void error(const YAML::Node& node, std::string message) {
    diagnostics_.error(where(node), std::move(message));
  }

  /// Calls handle(key, value) for each entry, and reports keys not in `allowed`.
  template <class Handler>
  void for_each_entry(const YAML::Node& map, std::string_view what,
                      const std::vector<std::string>& allowed, Handler&& handle) {
    if (!map.IsMap()) {
      error(map, fmt::format("{} must be a mapping of keys to values", what));
      return;
    }
    for (auto it = map.begin(); it != map.end(); ++it) {
      // Copies: yaml-cpp's iterator hands out a temporary pair, so references would dangle.
      const YAML::Node key = it->first;
      const YAML::Node value = it->second;
      const std::string name = key.IsScalar() ? key.Scalar() : std::string();
      if (std::find(allowed.begin(), allowed.end(), name) == allowed.end()) {
        error(key,
              fmt::format("unknown key '{}' in {}{}", name, what, did_you_mean(name, allowed)));
        continue;
      }
      handle(name, value);
    }
  }

  template <class T>
  bool read(const YAML::Node& node, std::string_view key, T& out, std::string_view expected) {
    if (!node.IsScalar()) {
      error(node, fmt::format("'{}' expects {}", key, expected));
      return false;
    }
    try {
      out = node.as<T>();
      return true;
    } catch (const YAML::Exception&) {
      error(node, fmt::format("'{}' expects {}, got '{}'", key, expected, node.Scalar()));
      return false;
    }
  }

  /// YAML forbids a key twice in one mapping; yaml-cpp keeps both and lookups see one, so a
  /// second 'nodes:' or a parameter given twice would silently win or lose. Walks the whole tree.
  void report_duplicate_keys(const YAML::Node& node, const std::string& file) {
    if (node.IsSequence()) {
      for (const auto& item : node)
        report_duplicate_keys(item, file);
      return;
    }
    if (!node.IsMap()) return;
    std::map<std::string, int> first_line;
    for (auto it = node.begin(); it != node.end(); ++it) {
      const YAML::Node key = it->first;
      const YAML::Node value = it->second;
      if (key.IsScalar()) {
        const auto [entry, fresh] = first_line.emplace(key.Scalar(), key.Mark().line + 1);
        if (!fresh) {
          diagnostics_.error(
              {file, key.Mark().line + 1, key.Mark().column + 1},
              fmt::format("duplicate key '{}' (first at line {})", key.Scalar(), entry->second));
        }
      }
      report_duplicate_keys(value, file);
    }
  }

  /// One YAML document, or an error naming where the second one starts.
  std::optional<YAML::Node> load_single_document(const std::string& text, const std::string& file,
                                                 const char* what) {
    if (const auto problem = yaml_text_problem(text, what)) {
      diagnostics_.error({file, problem->line, problem->column}, problem->message);
      return std::nullopt;
    }
    YamlDocument document;
    try {
      document = load_one_yaml_document(text);
    } catch (const YAML::DeepRecursion& e) {
      diagnostics_.error({file, e.mark.line + 1, e.mark.column + 1},
                         fmt::format("invalid YAML: nested {} levels deep, more than the parser "
                                     "allows",
                                     e.depth()));
      return std::nullopt;
    } catch (const YAML::ParserException& e) {
      diagnostics_.error({file, e.mark.line + 1, e.mark.column + 1},
                         fmt::format("invalid YAML: {}", e.msg));
      return std::nullopt;
    }
    if (document.next_document) {
      const YAML::Mark second = *document.next_document;
      diagnostics_.error({file, second.line >= 0 ? second.line + 1 : 1,
                          second.column >= 0 ? second.column + 1 : 1},
                         fmt::format("{} holds more than one YAML document; it must be one (the "
                                     "next starts here: after a '---', or with text that follows "
                                     "the end of the first)",
                                     what));
      return std::nullopt;
    }
    YAML::Node root = document.root;
    if (const auto problem = yaml_expansion_problem(root, what)) {
      diagnostics_.error({file, 1, 1}, *problem);
      return std::nullopt;
    }
    report_duplicate_keys(root, file);
    return root;
  }

  std::optional<GraphSpec> parse(const std::string& text) {
    const auto loaded = load_single_document(text, file_.string(), "the graph file");
    if (!loaded) return std::nullopt;
    const YAML::Node root = *loaded;
    GraphSpec graph;
    graph.file = file_;
    if (!root.IsMap()) {
      diagnostics_.error({file_.string(), 1, 1},
                         "a graph file is a mapping with 'scheduler', 'nodes' and 'connections'");
      return graph;
    }
    bool saw_nodes = false;
    for_each_entry(
        root, "the graph file",
        {"omniflow", "description", "plugin_path", "scheduler", "nodes", "connections", "dds"},
        [&](const std::string& key, const YAML::Node& value) {
          if (key == "omniflow") {
            int version = 0;
            if (read(value, key, version, "the format version number") &&
                version != kFormatVersion) {
              error(value, fmt::format("graph format version {} is not supported (this omniflow "
                                       "reads version {})",
                                       version, kFormatVersion));
            }
          } else if (key == "plugin_path") {
            parse_plugin_path(value, graph);
          } else if (key == "scheduler") {
            parse_scheduler(value, graph.scheduler);
          } else if (key == "nodes") {
            saw_nodes = true;
            parse_nodes(value, graph);
          } else if (key == "connections") {
            parse_connections(value, graph);
          } else if (key == "dds") {
            parse_dds(value, graph.dds);
          }
        });
    if (!saw_nodes) diagnostics_.error({file_.string(), 1, 1}, "the graph has no 'nodes' list");
    return graph;
  }

 private:
  std::filesystem::path directory() const { return file_.parent_path(); }

  void parse_plugin_path(const YAML::Node& value, GraphSpec& graph) {
    auto add = [&](const YAML::Node& entry) {
      std::string text;
      if (!read(entry, "plugin_path", text, "a directory")) return;
      std::filesystem::path path = directory() / text;
      std::error_code ec;
      if (!std::filesystem::is_directory(path, ec)) {
        diagnostics_.warning(where(entry), fmt::format("plugin_path directory '{}' does not exist",
                                                       path.lexically_normal().string()));
      }
      graph.plugin_path.push_back(path.lexically_normal());
    };
    if (value.IsSequence()) {
      for (const auto& entry : value)
        add(entry);
    } else {
      add(value);
    }
  }

  /// A ROS 2 name, relative: segments of letters, digits and '_', not starting with a digit,
  /// joined by single '/' (ROS 2's rules for topic names and namespaces).
  static bool valid_ros_name(std::string_view name) {
    if (name.empty()) return false;
    std::size_t start = 0;
    while (start <= name.size()) {
      const std::size_t end = std::min(name.find('/', start), name.size());
      const std::string_view segment = name.substr(start, end - start);
      if (segment.empty() || std::isdigit(static_cast<unsigned char>(segment[0]))) return false;
      for (char c : segment) {
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
      }
      start = end + 1;
    }
    return true;
  }

  void parse_dds(const YAML::Node& value, DdsSpec& dds) {
    dds.enabled = true;  // unless it says enabled: false
    dds.location = where(value);
    dds.namespace_location = dds.location;
    for_each_entry(
        value, "dds",
        {"enabled", "domain_id", "namespace", "config", "health_rate_hz", "publisher_spin_s",
         "publish"},
        [&](const std::string& key, const YAML::Node& v) {
          if (key == "enabled") {
            read(v, key, dds.enabled, "true or false");
          } else if (key == "domain_id") {
            // DDS maps domains to UDP ports: 0-232 is what the RTPS port formula allows.
            if (read(v, key, dds.domain_id, "a DDS domain id") && dds.domain_id > 232) {
              error(v, fmt::format("domain_id must be within [0, 232], got {}", dds.domain_id));
            }
          } else if (key == "namespace") {
            dds.namespace_location = where(v);
            if (read(v, key, dds.robot_namespace, "a ROS 2 namespace") &&
                !dds.robot_namespace.empty() && !valid_ros_name(dds.robot_namespace)) {
              error(v, fmt::format("namespace '{}' is not a ROS 2 name (letters, digits and '_' "
                                   "in segments joined by '/', no leading '/' or digit)",
                                   dds.robot_namespace));
            }
          } else if (key == "config") {
            std::string text;
            if (!read(v, key, text, "a Cyclone DDS XML file")) return;
            dds.config = (directory() / text).lexically_normal();
            std::error_code ec;
            if (!std::filesystem::is_regular_file(dds.config, ec)) {
              error(v, fmt::format("dds config '{}' does not exist", dds.config.string()));
            }
          } else if (key == "health_rate_hz") {
            if (read(v, key, dds.health_rate_hz, "a rate in Hz") &&
                !(dds.health_rate_hz >= 0.0 && dds.health_rate_hz <= 100.0)) {
              error(v, "health_rate_hz must be within [0, 100] (0: no health topic)");
            }
          } else if (key == "publisher_spin_s") {
            if (read(v, key, dds.publisher_spin_s, "a time in seconds") &&
                !(dds.publisher_spin_s >= 0.0 && dds.publisher_spin_s <= 1.0)) {
              error(v,
                    "publisher_spin_s must be within [0, 1] (0: the publisher threads sleep "
                    "as soon as their queues are empty)");
            }
          } else if (key == "publish") {
            parse_dds_publish(v, dds);
          }
        });
  }

  void parse_dds_publish(const YAML::Node& value, DdsSpec& dds) {
    if (!value.IsSequence()) {
      error(value, "'publish' must be a list of {channel, topic, ...} entries");
      return;
    }
    for (const auto& entry : value) {
      DdsTopicSpec topic;
      topic.location = where(entry);
      topic.profile_location = topic.location;
      bool has_channel = false;
      bool has_topic = false;
      for_each_entry(
          entry, "a dds publish entry",
          {"channel", "topic", "profile", "ros_type", "rate_hz", "reliability", "durability",
           "depth", "queue_kib"},
          [&](const std::string& key, const YAML::Node& v) {
            if (key == "channel") {
              topic.channel_location = where(v);
              has_channel = read(v, key, topic.channel, "a channel, node.port");
            } else if (key == "topic") {
              topic.topic_location = where(v);
              has_topic = read(v, key, topic.topic, "a topic name");
              if (has_topic && !valid_ros_name(topic.topic)) {
                error(v, fmt::format("topic '{}' is not a relative ROS 2 name (letters, digits "
                                     "and '_' in segments joined by '/')",
                                     topic.topic));
              }
            } else if (key == "profile") {
              topic.profile_location = where(v);
              std::string profile;
              if (!read(v, key, profile, "ros2 or omniflow")) return;
              if (profile == "ros2") {
                topic.profile = DdsProfile::kRos2;
              } else if (profile == "omniflow") {
                topic.profile = DdsProfile::kOmniflow;
              } else {
                error(v, fmt::format("profile '{}' is not ros2 or omniflow", profile));
              }
            } else if (key == "ros_type") {
              topic.profile_location = where(v);
              read(v, key, topic.ros_type, "a ROS 2 type, pkg/msg/Name");
            } else if (key == "rate_hz") {
              if (read(v, key, topic.rate_hz, "a rate in Hz") &&
                  !(topic.rate_hz >= 0.0 && topic.rate_hz <= 1e6)) {
                error(v, "rate_hz must be within [0, 1e6] (0: every message)");
              }
            } else if (key == "reliability") {
              std::string text;
              if (!read(v, key, text, "best_effort or reliable")) return;
              if (text == "best_effort") {
                topic.reliability = DdsReliability::kBestEffort;
              } else if (text == "reliable") {
                topic.reliability = DdsReliability::kReliable;
              } else {
                error(v, fmt::format("reliability '{}' is not best_effort or reliable", text));
              }
            } else if (key == "durability") {
              std::string text;
              if (!read(v, key, text, "volatile or transient_local")) return;
              if (text == "volatile") {
                topic.durability = DdsDurability::kVolatile;
              } else if (text == "transient_local") {
                topic.durability = DdsDurability::kTransientLocal;
              } else {
                error(v, fmt::format("durability '{}' is not volatile or transient_local", text));
              }
            } else if (key == "depth") {
              if (read(v, key, topic.depth, "a history depth") &&
                  (topic.depth < 1 || topic.depth > 1000)) {
                error(v, fmt::format("depth must be within [1, 1000], got {}", topic.depth));
              }
            } else if (key == "queue_kib") {
              std::size_t kib = 0;
              if (read(v, key, kib, "a size in KiB") && (kib < 4 || kib > (std::size_t{1} << 20))) {
                error(v, fmt::format("queue_kib must be within [4, 1048576] (4 KiB to 1 GiB), "
                                     "got {}",
                                     kib));
              }
              topic.queue_bytes = kib << 10;
            }
          });
      if (!entry.IsMap()) continue;
      if (!has_channel) error(entry, "dds publish entry has no 'channel' (node.port)");
      if (!has_topic) error(entry, "dds publish entry has no 'topic'");
      if (topic.durability == DdsDurability::kTransientLocal &&
          topic.reliability == DdsReliability::kBestEffort) {
        error(entry,
              "durability transient_local needs reliability reliable: a late joiner "
              "cannot be sent history over best-effort");
      }
      dds.publish.push_back(std::move(topic));
    }
  }

  void parse_scheduler(const YAML::Node& value, SchedulerSettings& s) {
    s.location = where(value);
    s.base_rate_location = s.location;
    s.threads_location = s.location;
    for_each_entry(
        value, "scheduler",
        {"mode", "base_rate_hz", "duration_s", "seed", "threads", "priority", "control_cpu"},
        [&](const std::string& key, const YAML::Node& v) {
          if (key == "mode") {
            std::string mode;
            if (!read(v, key, mode, "'simulated' or 'realtime'")) return;
            if (mode == "simulated") {
              s.mode = SchedulerMode::kSimulated;
            } else if (mode == "realtime") {
              s.mode = SchedulerMode::kRealtime;
            } else {
              error(v, fmt::format("scheduler mode '{}' is not 'simulated' or 'realtime'", mode));
            }
          } else if (key == "base_rate_hz") {
            s.base_rate_location = where(v);
            if (read(v, key, s.base_rate_hz, "a rate in Hz") &&
                !(s.base_rate_hz > 0.0 && s.base_rate_hz <= 1e9)) {
              error(v, "base_rate_hz must be greater than 0 and at most 1e9 (a 1 ns period)");
            }
          } else if (key == "duration_s") {
            // Logical time is int64 nanoseconds: a duration must fit, or it wraps negative and
            // the run never ends.
            if (read(v, key, s.duration_s, "a duration in seconds") &&
                !(s.duration_s >= 0.0 && s.duration_s <= kMaxDurationS)) {
              error(v, fmt::format("duration_s must be 0 (run until stopped) or a finite number of "
                                   "seconds up to {:g} (about 30 years), got {}",
                                   kMaxDurationS, v.Scalar()));
            }
          } else if (key == "seed") {
            read(v, key, s.seed, "a non-negative integer");
          } else if (key == "threads") {
            s.threads_location = where(v);
            if (read(v, key, s.threads, "a thread count") && (s.threads < 1 || s.threads > 64)) {
              error(v, fmt::format("threads must be within [1, 64], got {}", s.threads));
            }
          } else if (key == "control_cpu") {
            if (read(v, key, s.control_cpu, "a CPU number, or -1 for none") &&
                (s.control_cpu < -1 || s.control_cpu >= CPU_SETSIZE)) {
              error(v, fmt::format("control_cpu must be -1 (not pinned) or a CPU number, got {}",
                                   s.control_cpu));
            }
          } else if (key == "priority") {
            if (read(v, key, s.priority, "a SCHED_FIFO priority") &&
                (s.priority < 1 || s.priority > 99)) {
              error(v, fmt::format("priority must be within [1, 99], got {}", s.priority));
            }
          }
        });
  }

  static bool valid_identifier(std::string_view name) {
    if (name.empty() || !(std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_')) {
      return false;
    }
    return std::all_of(name.begin(), name.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
    });
  }

  void parse_nodes(const YAML::Node& value, GraphSpec& graph) {
    if (!value.IsSequence()) {
      error(value, "'nodes' must be a list of nodes");
      return;
    }
    std::map<std::string, SourceLocation> seen;
    for (const auto& entry : value) {
      NodeSpec node;
      node.location = where(entry);
      bool has_name = false;
      bool has_plugin = false;
      for_each_entry(
          entry, "node",
          {"name", "plugin", "rate_hz", "trigger", "deadline_s", "group", "thread", "on_miss",
           "on_failure", "source", "params"},
          [&](const std::string& key, const YAML::Node& v) {
            if (key == "name") {
              has_name = read(v, key, node.name, "a node name");
              node.location = where(v);
              if (has_name && !valid_identifier(node.name)) {
                error(v, fmt::format("node name '{}' must be letters, digits and '_', not starting "
                                     "with a digit",
                                     node.name));
              }
            } else if (key == "plugin") {
              has_plugin = read(v, key, node.plugin, "a plugin name");
              node.plugin_location = where(v);
            } else if (key == "rate_hz") {
              double rate = 0.0;
              node.rate_location = where(v);
              if (read(v, key, rate, "a rate in Hz")) {
                if (!std::isfinite(rate)) error(v, "rate_hz must be a finite number of Hz");
                node.rate_hz = rate;
              }
            } else if (key == "trigger") {
              read(v, key, node.trigger, "an input port name");
              node.trigger_location = where(v);
            } else if (key == "deadline_s") {
              double deadline = 0.0;
              node.deadline_location = where(v);
              if (read(v, key, deadline, "a duration in seconds")) {
                if (!(std::isfinite(deadline) && std::abs(deadline) <= kMaxDurationS)) {
                  error(v, "deadline_s must be a finite number of seconds");
                }
                node.deadline_s = deadline;
              }
            } else if (key == "group" || key == "thread") {
              read(v, key, node.group, "a group name");
            } else if (key == "source") {
              read(v, key, node.source, "true or false");
            } else if (key == "on_miss") {
              std::string policy;
              if (!read(v, key, policy, "skip, hold or stop")) return;
              if (policy == "skip") {
                node.on_miss = MissPolicy::kSkip;
              } else if (policy == "hold") {
                node.on_miss = MissPolicy::kHold;
              } else if (policy == "stop") {
                node.on_miss = MissPolicy::kStop;
              } else {
                error(v, fmt::format("on_miss '{}' is not skip, hold or stop", policy));
              }
            } else if (key == "on_failure") {
              std::string policy;
              if (!read(v, key, policy, "stop_graph or continue")) return;
              if (policy == "stop_graph") {
                node.on_failure = FailurePolicy::kStopGraph;
              } else if (policy == "continue") {
                node.on_failure = FailurePolicy::kContinue;
              } else {
                error(v, fmt::format("on_failure '{}' is not stop_graph or continue", policy));
              }
            } else if (key == "params") {
              parse_params(v, node);
            }
          });
      if (!entry.IsMap()) continue;
      if (!has_name) {
        error(entry, "node has no 'name'");
        continue;
      }
      if (!has_plugin) error(entry, fmt::format("node '{}' has no 'plugin'", node.name));
      if (has_plugin && node.plugin.empty()) {
        diagnostics_.error(node.plugin_location,
                           fmt::format("node '{}' has an empty 'plugin' (name a plugin; `omniflow "
                                       "plugins` lists them)",
                                       node.name));
      }
      if (auto [it, inserted] = seen.emplace(node.name, node.location); !inserted) {
        diagnostics_.error(node.location,
                           fmt::format("duplicate node '{}' (first defined at line {})", node.name,
                                       it->second.line));
        continue;
      }
      graph.nodes.push_back(std::move(node));
    }
  }

  void parse_params(const YAML::Node& value, NodeSpec& node) {
    if (!value.IsMap()) {
      error(value, "'params' must be a mapping of parameter names to values");
      return;
    }
    for (auto it = value.begin(); it != value.end(); ++it) {
      const YAML::Node key = it->first;
      const YAML::Node setting_value = it->second;
      const std::string name = key.as<std::string>("");
      ParamSetting setting{setting_value, where(setting_value), where(key), directory()};
      if (setting_value.IsMap()) {
        if (!resolve_file_reference(setting_value, setting)) continue;
      }
      node.params[name] = std::move(setting);
    }
  }

  /// `{file: ../config/robot.yaml, key: wheel.radius_m}` stands for that value in that file, and
  /// later messages about it point into that file.
  bool resolve_file_reference(const YAML::Node& reference, ParamSetting& setting) {
    const YAML::Node file_node = reference["file"];
    const YAML::Node key_node = reference["key"];
    if (!file_node || !key_node || reference.size() != 2) {
      error(reference, "a parameter given as a mapping must be {file: PATH, key: DOTTED.KEY}");
      return false;
    }
    const std::filesystem::path path =
        (directory() / file_node.as<std::string>("")).lexically_normal();
    YAML::Node document;
    try {
      std::error_code ec;
      const auto status = std::filesystem::status(path, ec);
      if (!std::filesystem::exists(status)) {
        error(file_node, fmt::format("parameter file '{}' not found", path.string()));
        return false;
      }
      if (!std::filesystem::is_regular_file(status)) {
        error(file_node, fmt::format("parameter file '{}' is {}", path.string(),
                                     std::filesystem::is_directory(status)
                                         ? "a directory"
                                         : "not a regular file (a FIFO or a device?)"));
        return false;
      }
      std::ifstream in(path);
      if (!in) {
        error(file_node,
              fmt::format("parameter file '{}' cannot be read: permission denied", path.string()));
        return false;
      }
      std::stringstream buffer;
      buffer << in.rdbuf();
      const auto loaded = load_single_document(buffer.str(), path.string(), "the parameter file");
      if (!loaded) return false;
      document = *loaded;
    } catch (const YAML::ParserException& e) {
      diagnostics_.error({path.string(), e.mark.line + 1, e.mark.column + 1},
                         fmt::format("invalid YAML: {}", e.msg));
      return false;
    }
    const std::string key = key_node.as<std::string>("");
    YAML::Node current = document;
    std::string_view rest(key);
    while (true) {
      const auto dot = rest.find('.');
      const std::string part(rest.substr(0, dot));
      if (!current.IsMap() || !current[part]) {
        error(key_node, fmt::format("key '{}' not found in '{}'", key, path.string()));
        return false;
      }
      current = current[part];
      if (dot == std::string_view::npos) break;
      rest.remove_prefix(dot + 1);
    }
    setting.value = current;
    setting.location = where(current, path);
    setting.base_directory = path.parent_path();
    return true;
  }

  bool parse_port_ref(const YAML::Node& at, std::string_view text, PortRef& ref) {
    auto trim = [](std::string_view s) {
      while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front())))
        s.remove_prefix(1);
      while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back())))
        s.remove_suffix(1);
      return s;
    };
    text = trim(text);
    const auto dot = text.find('.');
    if (dot == std::string_view::npos || dot == 0 || dot + 1 == text.size()) {
      error(at, fmt::format("'{}' is not of the form node.port", text));
      return false;
    }
    ref.node = std::string(text.substr(0, dot));
    ref.port = std::string(text.substr(dot + 1));
    return true;
  }

  void parse_connections(const YAML::Node& value, GraphSpec& graph) {
    if (!value.IsSequence()) {
      error(value, "'connections' must be a list of 'from_node.port -> to_node.port'");
      return;
    }
    for (const auto& entry : value) {
      ConnectionSpec connection;
      connection.location = where(entry);
      if (entry.IsScalar()) {
        const std::string text = entry.Scalar();
        const auto arrow = text.find("->");
        if (arrow == std::string::npos) {
          error(entry,
                fmt::format("connection '{}' must read 'from_node.port -> to_node.port'", text));
          continue;
        }
        if (!parse_port_ref(entry, std::string_view(text).substr(0, arrow), connection.from) ||
            !parse_port_ref(entry, std::string_view(text).substr(arrow + 2), connection.to)) {
          continue;
        }
      } else if (entry.IsMap()) {
        bool ok = true;
        std::string from;
        std::string to;
        for_each_entry(entry, "connection", {"from", "to", "delay"},
                       [&](const std::string& key, const YAML::Node& v) {
                         if (key == "from") ok &= read(v, key, from, "node.port");
                         if (key == "to") ok &= read(v, key, to, "node.port");
                         if (key == "delay") ok &= read(v, key, connection.delay, "true or false");
                       });
        if (from.empty() || to.empty()) {
          error(entry, "connection needs both 'from' and 'to'");
          continue;
        }
        if (!ok || !parse_port_ref(entry["from"], from, connection.from) ||
            !parse_port_ref(entry["to"], to, connection.to)) {
          continue;
        }
      } else {
        error(entry, "connection must be 'a.out -> b.in' or {from: a.out, to: b.in, delay: true}");
        continue;
      }
      graph.connections.push_back(std::move(connection));
    }
  }

  std::filesystem::path file_;
  Diagnostics& diagnostics_;
};

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

std::vector<std::string> split_choices(const char* choices) {
  std::vector<std::string> out;
  if (choices == nullptr) return out;
  std::string_view rest(choices);
  while (true) {
    const auto bar = rest.find('|');
    out.emplace_back(rest.substr(0, bar));
    if (bar == std::string_view::npos) break;
    rest.remove_prefix(bar + 1);
  }
  return out;
}

std::string format_number(double value) {
  return fmt::format("{:g}", value);
}

std::optional<ParamValue> convert_param(const ParamDecl& decl, const YAML::Node& value,
                                        const SourceLocation& location,
                                        const std::filesystem::path& base_directory,
                                        std::string_view node, Diagnostics& diagnostics) {
  const std::string label = fmt::format("parameter '{}' of node '{}'", decl.name, node);
  if (!value.IsScalar()) {
    diagnostics.error(location,
                      fmt::format("{} expects a single {} value", label, to_string(decl.type)));
    return std::nullopt;
  }
  const std::string text = value.Scalar();
  auto type_error = [&] {
    diagnostics.error(location, fmt::format("{} expects {}, got '{}'", label,
                                            decl.type == ParamType::kInt      ? "an integer"
                                            : decl.type == ParamType::kDouble ? "a number"
                                                                              : "true or false",
                                            text));
    return std::nullopt;
  };
  auto check_range = [&](double number) -> bool {
    if (number < decl.min || number > decl.max) {
      diagnostics.error(location, fmt::format("{} = {} is out of range [{}, {}]{}", label, text,
                                              format_number(decl.min), format_number(decl.max),
                                              *decl.unit ? fmt::format(" {}", decl.unit) : ""));
      return false;
    }
    return true;
  };
  try {
    switch (decl.type) {
      case ParamType::kBool:
        return ParamValue(value.as<bool>());
      case ParamType::kInt: {
        const auto number = value.as<std::int64_t>();
        if (!check_range(static_cast<double>(number))) return std::nullopt;
        return ParamValue(number);
      }
      case ParamType::kDouble: {
        const auto number = value.as<double>();
        if (std::isnan(number)) return type_error();
        if (!check_range(number)) return std::nullopt;
        return ParamValue(number);
      }
      case ParamType::kString: {
        const auto choices = split_choices(decl.choices);
        if (!choices.empty() && std::find(choices.begin(), choices.end(), text) == choices.end()) {
          diagnostics.error(location, fmt::format("{} = '{}' is not one of {}{}", label, text,
                                                  decl.choices, did_you_mean(text, choices)));
          return std::nullopt;
        }
        return ParamValue(text);
      }
      case ParamType::kPath:
      case ParamType::kDirectory: {
        const auto path = (base_directory / text).lexically_normal();
        const bool want_directory = decl.type == ParamType::kDirectory;
        std::error_code ec;
        const auto status = std::filesystem::status(path, ec);
        std::string problem;
        if (!std::filesystem::exists(status)) {
          problem = fmt::format("{} '{}' not found", want_directory ? "directory" : "file",
                                path.string());
        } else if (want_directory && !std::filesystem::is_directory(status)) {
          problem = fmt::format("'{}' is not a directory", path.string());
        } else if (!want_directory && std::filesystem::is_directory(status)) {
          problem = fmt::format("'{}' is a directory; this parameter names a file", path.string());
        } else if (!want_directory && !std::filesystem::is_regular_file(status)) {
          problem = fmt::format("'{}' is not a regular file (a FIFO or a device?)", path.string());
        } else if (access(path.c_str(), want_directory ? (R_OK | X_OK) : R_OK) != 0) {
          problem = fmt::format("'{}' cannot be read: permission denied", path.string());
        }
        if (!problem.empty()) {
          diagnostics.error(location, fmt::format("{}: {}", label, problem));
          return std::nullopt;
        }
        return ParamValue(path.string());
      }
    }
  } catch (const YAML::Exception&) {
    return type_error();
  }
  return std::nullopt;
}

/// Ticks of the base period in `seconds`, or nullopt if it is not a whole number of them.
std::optional<std::int64_t> to_ticks(double seconds, double base_rate_hz) {
  const double ticks = seconds * base_rate_hz;
  const double rounded = std::round(ticks);
  // Past 2^62 ticks the count no longer fits the int64 schedule arithmetic (callers refuse
  // such times with their own message first; this keeps the conversion defined regardless).
  if (!std::isfinite(rounded) || std::abs(rounded) > 0x1p62) return std::nullopt;
  if (std::abs(ticks - rounded) > 1e-9 * std::max(1.0, std::abs(ticks))) return std::nullopt;
  return static_cast<std::int64_t>(rounded);
}

}  // namespace

std::optional<GraphSpec> parse_graph_text(const std::string& text,
                                          const std::filesystem::path& file,
                                          Diagnostics& diagnostics) {
  return Parser(file, diagnostics).parse(text);
}

std::optional<GraphSpec> parse_graph_file(const std::filesystem::path& file,
                                          Diagnostics& diagnostics) {
  // Say which it is before opening: a FIFO would block in open(), a directory reads as empty.
  std::error_code ec;
  const auto status = std::filesystem::status(file, ec);
  std::string problem;
  if (!std::filesystem::exists(status)) {
    problem = "no such graph file";
  } else if (std::filesystem::is_directory(status)) {
    problem = "is a directory, not a graph file";
  } else if (!std::filesystem::is_regular_file(status)) {
    problem = "is not a regular file (a FIFO or a device?); a graph is a YAML file";
  } else if (access(file.c_str(), R_OK) != 0) {
    problem = "cannot be read: permission denied";
  }
  std::ifstream in;
  if (problem.empty()) {
    in.open(file);
    if (!in) problem = "cannot be read";
  }
  if (!problem.empty()) {
    diagnostics.error({file.string(), 0, 0}, problem);
    return std::nullopt;
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  return parse_graph_text(text, std::filesystem::absolute(file, ec), diagnostics);
}

void apply_override(GraphSpec& graph, const std::string& assignment, Diagnostics& diagnostics) {
  const SourceLocation here{"<command line>", 0, 0};
  const auto equals = assignment.find('=');
  const auto dot = assignment.find('.');
  if (equals == std::string::npos || dot == std::string::npos || dot > equals) {
    diagnostics.error(here, fmt::format("--set '{}' must read node.param=value", assignment));
    return;
  }
  const std::string target = assignment.substr(0, dot);
  const std::string key = assignment.substr(dot + 1, equals - dot - 1);
  const std::string text = assignment.substr(equals + 1);
  YAML::Node value;
  try {
    value = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    diagnostics.error(here, fmt::format("--set {}: value '{}' is not valid YAML", target, text));
    return;
  }
  if (target == "scheduler") {
    // Re-parse through the file parser so the same checks and messages apply.
    YAML::Node doc;
    doc["nodes"] = YAML::Node(YAML::NodeType::Sequence);
    doc["scheduler"][key] = value;
    Diagnostics local;
    auto parsed = parse_graph_text(YAML::Dump(doc), "<command line>", local);
    for (const auto& d : local.all())
      diagnostics.error(here, "--set " + assignment + ": " + d.message);
    if (!local.has_errors() && parsed) {
      const SchedulerSettings& s = parsed->scheduler;
      if (key == "mode") graph.scheduler.mode = s.mode;
      if (key == "base_rate_hz") graph.scheduler.base_rate_hz = s.base_rate_hz;
      if (key == "duration_s") graph.scheduler.duration_s = s.duration_s;
      if (key == "seed") graph.scheduler.seed = s.seed;
      if (key == "threads") graph.scheduler.threads = s.threads;
      if (key == "priority") graph.scheduler.priority = s.priority;
      if (key == "control_cpu") graph.scheduler.control_cpu = s.control_cpu;
    }
    return;
  }
  if (target == "dds") {
    YAML::Node doc;
    doc["nodes"] = YAML::Node(YAML::NodeType::Sequence);
    doc["dds"][key] = value;
    Diagnostics local;
    auto parsed = parse_graph_text(YAML::Dump(doc), "<command line>", local);
    for (const auto& d : local.all())
      diagnostics.error(here, "--set " + assignment + ": " + d.message);
    if (local.has_errors() || !parsed) return;
    const DdsSpec& d = parsed->dds;
    if (key == "enabled") graph.dds.enabled = d.enabled;
    if (key == "domain_id") graph.dds.domain_id = d.domain_id;
    if (key == "namespace") graph.dds.robot_namespace = d.robot_namespace;
    if (key == "health_rate_hz") graph.dds.health_rate_hz = d.health_rate_hz;
    if (key == "publisher_spin_s") graph.dds.publisher_spin_s = d.publisher_spin_s;
    if (key == "config") graph.dds.config = d.config;
    if (key == "publish") {
      diagnostics.error(here, "--set dds.publish: edit the graph file's dds.publish list instead");
    }
    return;
  }
  for (auto& node : graph.nodes) {
    if (node.name == target) {
      std::error_code ec;
      node.params[key] = ParamSetting{value, here, here, std::filesystem::current_path(ec)};
      return;
    }
  }
  std::vector<std::string> names;
  for (const auto& node : graph.nodes)
    names.push_back(node.name);
  diagnostics.error(here, fmt::format("--set {}: no node named '{}'{}", assignment, target,
                                      did_you_mean(target, names)));
}

std::string ResolvedGraph::channel_name(int channel) const {
  const auto& c = channels[static_cast<std::size_t>(channel)];
  return nodes[static_cast<std::size_t>(c.producer)].name + "." + c.port;
}

int ResolvedGraph::find_node(std::string_view name) const {
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (nodes[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

namespace {

/// Element `i` of a vector indexed by an int node, port or channel number.
template <class Vector>
auto& at(Vector& vector, int i) {
  return vector[static_cast<std::size_t>(i)];
}

/// Checks a GraphSpec against the plugins, one concern per method, and builds the runnable graph.
/// Every problem goes to the diagnostics; later checks skip what earlier ones could not resolve,
/// so one mistake gives one message, not a cascade.
class Resolver final {
 public:
  Resolver(const GraphSpec& graph, PluginRegistry& registry, Diagnostics& diagnostics)
      : graph_(graph),
        registry_(registry),
        diagnostics_(diagnostics),
        plugins_(graph.nodes.size(), nullptr),
        nodes_(graph.nodes.size()) {
    for (const auto& node : graph.nodes)
      node_names_.push_back(node.name);
  }

  std::optional<ResolvedGraph> resolve() {
    const std::size_t errors_before = diagnostics_.error_count();
    check_base_period();
    for (std::size_t i = 0; i < graph_.nodes.size(); ++i)
      resolve_node(static_cast<int>(i));
    for (const auto& connection : graph_.connections)
      resolve_connection(connection);
    check_inputs();
    const std::vector<int> order = execution_order();
    if (diagnostics_.error_count() != errors_before) return std::nullopt;
    ResolvedGraph resolved = build(order);
    resolve_dds(resolved);
    if (diagnostics_.error_count() != errors_before) return std::nullopt;
    return resolved;
  }

 private:
  struct Edge {
    int from_node;
    int from_output;
    int to_node;
    int to_input;
    bool delay;
    SourceLocation location;
  };

  const SchedulerSettings& scheduler() const { return graph_.scheduler; }

  void check_base_period() {
    const double exact = 1e9 / scheduler().base_rate_hz;
    base_period_ns_ = static_cast<std::int64_t>(std::llround(exact));
    if (base_period_ns_ < 1 || std::abs(exact - static_cast<double>(base_period_ns_)) > 1e-6) {
      diagnostics_.error(scheduler().base_rate_location,
                         fmt::format("base_rate_hz {} gives a base period of {} ns, which is not "
                                     "a whole number of nanoseconds",
                                     format_number(scheduler().base_rate_hz), exact));
    }
  }

  void resolve_node(int index) {
    const NodeSpec& spec = at(graph_.nodes, index);
    ResolvedNode& out = at(nodes_, index);
    out.name = spec.name;
    out.group = spec.group;
    out.source = spec.source;
    out.on_miss = spec.on_miss;
    out.on_failure = spec.on_failure;
    out.seed = splitmix64(scheduler().seed ^ XXH3_64bits(spec.name.data(), spec.name.size()));
    if (spec.plugin.empty()) return;
    const LoadedPlugin* plugin = find_plugin(spec);
    at(plugins_, index) = plugin;
    if (plugin == nullptr) return;
    out.plugin_name = std::string(plugin->name());
    out.plugin_file = plugin->file;
    out.library = plugin->library;
    out.descriptor = plugin->descriptor;
    out.params = resolve_params(spec, *plugin);
    for (std::size_t p = 0; p < plugin->descriptor->port_count; ++p) {
      const PortDecl& port = plugin->descriptor->ports[p];
      if (port.direction == PortDirection::kInput) {
        out.inputs.push_back({&port, -1, false});
      } else {
        out.output_declarations.push_back(&port);
        out.outputs.push_back(-1);
      }
    }
    resolve_timing(spec, *plugin, out);
  }

  const LoadedPlugin* find_plugin(const NodeSpec& spec) {
    const bool is_file = spec.plugin.find('/') != std::string::npos || spec.plugin.ends_with(".so");
    if (is_file) {
      std::string error;
      const auto* plugin =
          registry_.add_file((graph_.file.parent_path() / spec.plugin).lexically_normal(), error);
      if (plugin == nullptr) diagnostics_.error(spec.plugin_location, error);
      return plugin;
    }
    if (const auto* plugin = registry_.find(spec.plugin)) return plugin;
    const auto names = registry_.names();
    std::vector<std::string> searched;
    for (const auto& directory : registry_.directories())
      searched.push_back(directory.string());
    std::string message = fmt::format(
        "unknown plugin '{}' for node '{}'{} ({}; searched {})", spec.plugin, spec.name,
        did_you_mean(spec.plugin, names),
        names.empty() ? "no plugins found" : fmt::format("available: {}", fmt::join(names, ", ")),
        searched.empty() ? "no existing directory" : fmt::format("{}", fmt::join(searched, ":")));
    // If a file of that name is on the path but did not load, that is the real answer.
    for (const auto& problem : registry_.problems()) {
      if (problem.find("omniflow_" + spec.plugin + ".so") != std::string::npos) {
        message += "; " + problem;
      }
    }
    diagnostics_.error(spec.plugin_location, message);
    return nullptr;
  }

  /// Every setting must be declared; every declared parameter gets a checked value.
  Parameters resolve_params(const NodeSpec& spec, const LoadedPlugin& plugin) {
    const auto declared = plugin.param_names();
    for (const auto& [name, setting] : spec.params) {
      if (plugin.find_param(name) == nullptr) {
        diagnostics_.error(setting.key_location,
                           fmt::format("unknown parameter '{}' for node '{}' (plugin {}){}", name,
                                       spec.name, plugin.name(), did_you_mean(name, declared)));
      }
    }
    std::map<std::string, ParamValue, std::less<>> values;
    for (std::size_t p = 0; p < plugin.descriptor->param_count; ++p) {
      const ParamDecl& decl = plugin.descriptor->params[p];
      std::optional<ParamValue> value;
      if (auto it = spec.params.find(decl.name); it != spec.params.end()) {
        value = convert_param(decl, it->second.value, it->second.location,
                              it->second.base_directory, spec.name, diagnostics_);
      } else if (decl.default_value == nullptr) {
        diagnostics_.error(spec.location,
                           fmt::format("node '{}' is missing required parameter '{}' ({}{}): {}",
                                       spec.name, decl.name, to_string(decl.type),
                                       *decl.unit ? fmt::format(", {}", decl.unit) : "", decl.doc));
      } else {
        // A default that fails its own declaration is the plugin's bug; it is reported against
        // the plugin file. Text defaults are taken literally: YAML would read "" as null.
        const bool text = decl.type == ParamType::kString || decl.type == ParamType::kPath ||
                          decl.type == ParamType::kDirectory;
        value = convert_param(
            decl,
            text ? YAML::Node(std::string(decl.default_value)) : YAML::Load(decl.default_value),
            {plugin.file.string(), 0, 0}, graph_.file.parent_path(), spec.name, diagnostics_);
      }
      if (value) values.emplace(decl.name, std::move(*value));
    }
    return Parameters(std::move(values));
  }

  /// Exactly one of rate_hz and trigger; a deadline that fits (docs/scheduler.md, section 2).
  void resolve_timing(const NodeSpec& spec, const LoadedPlugin& plugin, ResolvedNode& out) {
    const double base_rate = scheduler().base_rate_hz;
    if (spec.rate_hz && !spec.trigger.empty()) {
      diagnostics_.error(
          spec.trigger_location,
          fmt::format("node '{}' has both rate_hz and trigger; give one", spec.name));
    } else if (!spec.rate_hz && spec.trigger.empty()) {
      diagnostics_.error(spec.location,
                         fmt::format("node '{}' needs rate_hz or a trigger input", spec.name));
    } else if (spec.rate_hz) {
      const double rate = *spec.rate_hz;
      if (!(rate > 0.0)) {
        diagnostics_.error(spec.rate_location,
                           fmt::format("rate_hz of node '{}' must be greater than 0", spec.name));
      } else if (1.0 / rate > kMaxDurationS) {
        diagnostics_.error(spec.rate_location,
                           fmt::format("rate_hz {} of node '{}' is less than once in the longest "
                                       "run ({:g} s)",
                                       format_number(rate), spec.name, kMaxDurationS));
      } else if (auto ticks = to_ticks(1.0 / rate, base_rate); !ticks || *ticks < 1) {
        diagnostics_.error(
            spec.rate_location,
            fmt::format("rate_hz {} of node '{}' does not divide the base rate {} Hz "
                        "(base_rate_hz / rate_hz = {:g} is not a whole number)",
                        format_number(rate), spec.name, format_number(base_rate),
                        base_rate / rate));
      } else {
        out.period_ticks = *ticks;
      }
    } else {
      for (std::size_t k = 0; k < out.inputs.size(); ++k) {
        if (spec.trigger == out.inputs[k].declaration->name)
          out.trigger_input = static_cast<int>(k);
      }
      if (out.trigger_input < 0) {
        diagnostics_.error(
            spec.trigger_location,
            fmt::format("trigger '{}' of node '{}' is not an input of plugin {}{}", spec.trigger,
                        spec.name, plugin.name(),
                        did_you_mean(spec.trigger, plugin.port_names(PortDirection::kInput))));
      }
    }
    out.deadline_ticks = out.period_ticks > 0 ? out.period_ticks : 1;
    if (!spec.deadline_s) return;
    if (*spec.deadline_s > kMaxDurationS) {
      diagnostics_.error(spec.deadline_location,
                         fmt::format("deadline_s {} of node '{}' is longer than the longest run "
                                     "({:g} s)",
                                     format_number(*spec.deadline_s), spec.name, kMaxDurationS));
      return;
    }
    const auto ticks = to_ticks(*spec.deadline_s, base_rate);
    if (!ticks || *ticks < 0) {
      diagnostics_.error(
          spec.deadline_location,
          fmt::format("deadline_s {} of node '{}' is not a whole number of base "
                      "periods (1/{} s) of at least 0",
                      format_number(*spec.deadline_s), spec.name, format_number(base_rate)));
    } else if (out.period_ticks > 0 && *ticks > out.period_ticks) {
      diagnostics_.error(spec.deadline_location,
                         fmt::format("deadline_s {} of node '{}' is longer than its period {} s",
                                     format_number(*spec.deadline_s), spec.name,
                                     format_number(1.0 / *spec.rate_hz)));
    } else {
      out.deadline_ticks = *ticks;
    }
  }

  int node_index(std::string_view name) const {
    const auto it = std::find(node_names_.begin(), node_names_.end(), name);
    return it == node_names_.end() ? -1 : static_cast<int>(it - node_names_.begin());
  }

  /// Index of the port among the node's ports of `direction`, or -1 after reporting why not.
  int find_port(const ConnectionSpec& c, int node, const PortRef& ref, PortDirection direction) {
    const LoadedPlugin& plugin = *at(plugins_, node);
    const PortDecl* decl = plugin.find_port(ref.port);
    const char* wanted = direction == PortDirection::kOutput ? "output" : "input";
    if (decl == nullptr) {
      const auto names = plugin.port_names(direction);
      diagnostics_.error(
          c.location,
          fmt::format("node '{}' (plugin {}) has no {} port '{}'{} ({}s: {})", ref.node,
                      plugin.name(), wanted, ref.port, did_you_mean(ref.port, names), wanted,
                      names.empty() ? "none" : fmt::format("{}", fmt::join(names, ", "))));
      return -1;
    }
    if (decl->direction != direction) {
      diagnostics_.error(
          c.location,
          fmt::format("'{}.{}' is an {}, but a connection goes from an output to an input",
                      ref.node, ref.port,
                      direction == PortDirection::kOutput ? "input" : "output"));
      return -1;
    }
    int index = 0;
    for (std::size_t p = 0; p < plugin.descriptor->port_count; ++p) {
      if (&plugin.descriptor->ports[p] == decl) return index;
      if (plugin.descriptor->ports[p].direction == direction) ++index;
    }
    return -1;
  }

  void resolve_connection(const ConnectionSpec& c) {
    const int from = node_index(c.from.node);
    const int to = node_index(c.to.node);
    for (const auto& [ref, index] : {std::pair{&c.from, from}, std::pair{&c.to, to}}) {
      if (index < 0) {
        diagnostics_.error(c.location,
                           fmt::format("connection names unknown node '{}'{}", ref->node,
                                       did_you_mean(ref->node, node_names_)));
      }
    }
    // The connection was written: even when its other end is broken (and reported), the input
    // must not be reported again as "not connected". One mistake, one message.
    if (to >= 0 && at(plugins_, to) != nullptr) {
      if (const PortDecl* decl = at(plugins_, to)->find_port(c.to.port);
          decl != nullptr && decl->direction == PortDirection::kInput) {
        const auto& inputs = at(nodes_, to).inputs;
        for (int k = 0; k < static_cast<int>(inputs.size()); ++k)
          if (at(inputs, k).declaration == decl) written_inputs_.insert({to, k});
      }
    }
    if (from < 0 || to < 0 || at(plugins_, from) == nullptr || at(plugins_, to) == nullptr) return;
    const int output = find_port(c, from, c.from, PortDirection::kOutput);
    const int input = find_port(c, to, c.to, PortDirection::kInput);
    if (output < 0 || input < 0) return;
    const auto out_type = at(at(nodes_, from).output_declarations, output)->type_name;
    const auto in_type = at(at(nodes_, to).inputs, input).declaration->type_name;
    if (out_type != in_type) {
      diagnostics_.error(
          c.location, fmt::format("port type mismatch: {}.{} is {}, {}.{} expects {}", c.from.node,
                                  c.from.port, out_type, c.to.node, c.to.port, in_type));
      return;
    }
    if (auto [it, inserted] = connected_inputs_.emplace(std::pair{to, input}, &c); !inserted) {
      diagnostics_.error(c.location,
                         fmt::format("input {}.{} is already connected (from {}.{} at line {})",
                                     c.to.node, c.to.port, it->second->from.node,
                                     it->second->from.port, it->second->location.line));
      return;
    }
    edges_.push_back({from, output, to, input, c.delay, c.location});
  }

  void check_inputs() {
    for (int i = 0; i < static_cast<int>(graph_.nodes.size()); ++i) {
      if (at(plugins_, i) == nullptr) continue;
      const NodeSpec& spec = at(graph_.nodes, i);
      const ResolvedNode& node = at(nodes_, i);
      for (int k = 0; k < static_cast<int>(node.inputs.size()); ++k) {
        const PortDecl& decl = *at(node.inputs, k).declaration;
        const bool connected = connected_inputs_.contains({i, k});
        if (!connected && written_inputs_.contains({i, k})) continue;  // its error is reported
        if (decl.required && !connected) {
          diagnostics_.error(spec.location,
                             fmt::format("required input '{}' of node '{}' ({}) is not connected",
                                         decl.name, spec.name, decl.type_name));
        } else if (k == node.trigger_input && !connected) {
          diagnostics_.error(spec.trigger_location,
                             fmt::format("trigger input '{}' of node '{}' is not connected",
                                         decl.name, spec.name));
        }
      }
      if (!spec.group.empty() && node.is_synchronous()) {
        diagnostics_.warning(spec.location,
                             fmt::format("node '{}' is synchronous (deadline 0), so it runs on the "
                                         "control loop and its group '{}' is ignored",
                                         spec.name, spec.group));
      }
    }
  }

  /// Topological order over same-instant edges (from a synchronous producer, without delay),
  /// ties broken by name (docs/scheduler.md, section 3). Reports a cycle if there is one.
  std::vector<int> execution_order() {
    const int n = static_cast<int>(graph_.nodes.size());
    std::vector<std::vector<int>> successors(graph_.nodes.size());
    std::vector<int> indegree(graph_.nodes.size(), 0);
    for (const auto& e : edges_) {
      if (!e.delay && at(nodes_, e.from_node).is_synchronous()) {
        at(successors, e.from_node).push_back(e.to_node);
        ++at(indegree, e.to_node);
      }
    }
    std::set<std::pair<std::string, int>> ready;
    for (int i = 0; i < n; ++i) {
      if (at(indegree, i) == 0) ready.emplace(at(graph_.nodes, i).name, i);
    }
    std::vector<int> order;
    while (!ready.empty()) {
      const int next = ready.begin()->second;
      ready.erase(ready.begin());
      order.push_back(next);
      for (int successor : at(successors, next)) {
        if (--at(indegree, successor) == 0)
          ready.emplace(at(graph_.nodes, successor).name, successor);
      }
    }
    if (static_cast<int>(order.size()) != n) report_cycle(successors, indegree);
    return order;
  }

  /// Names one cycle among the nodes that the topological sort could not place. Those include
  /// nodes downstream of a cycle, which are not on it, so a forward walk can run off the cycle
  /// into a sink. Every node left over still has a predecessor left over (that is why it was left),
  /// so a backward walk never leaves the set and must repeat a node: the repeat closes a cycle.
  /// The walk starts at the first left-over node by name and takes the first predecessor by name;
  /// the cycle is then turned to start at its first name, so the message is the same every time.
  void report_cycle(const std::vector<std::vector<int>>& successors,
                    const std::vector<int>& indegree) {
    const int n = static_cast<int>(graph_.nodes.size());
    auto name_of = [&](int index) -> const std::string& { return at(graph_.nodes, index).name; };
    std::vector<std::vector<int>> predecessors(graph_.nodes.size());
    for (int from = 0; from < n; ++from) {
      for (int to : at(successors, from)) {
        if (at(indegree, from) > 0 && at(indegree, to) > 0) at(predecessors, to).push_back(from);
      }
    }
    int current = -1;
    for (int i = 0; i < n; ++i) {
      if (at(indegree, i) > 0 && (current < 0 || name_of(i) < name_of(current))) current = i;
    }
    std::vector<int> backward;
    std::vector<int> position(graph_.nodes.size(), -1);
    while (at(position, current) < 0) {
      at(position, current) = static_cast<int>(backward.size());
      backward.push_back(current);
      int previous = -1;
      for (int candidate : at(predecessors, current)) {
        if (previous < 0 || name_of(candidate) < name_of(previous)) previous = candidate;
      }
      current = previous;  // never -1: see above
    }
    // backward[position(current)..] walked the cycle against its edges; reverse it to follow them.
    std::vector<int> cycle(backward.rbegin(), backward.rend() - at(position, current));
    const auto first = std::min_element(cycle.begin(), cycle.end(),
                                        [&](int a, int b) { return name_of(a) < name_of(b); });
    std::rotate(cycle.begin(), first, cycle.end());
    cycle.push_back(cycle.front());
    std::vector<std::string> names;
    for (int index : cycle)
      names.push_back(name_of(index));
    SourceLocation where = scheduler().location;
    for (const auto& e : edges_) {
      if (!e.delay && e.from_node == cycle[0] && e.to_node == cycle[1]) {
        where = e.location;
        break;
      }
    }
    diagnostics_.error(where, fmt::format("cycle without a delay: {} (every node in it is "
                                          "synchronous; mark one connection 'delay: true' or give "
                                          "a node a deadline_s)",
                                          fmt::join(names, " -> ")));
  }

  /// The `dds:` section against the channels: each names one, the ROS 2 type is a twin of the
  /// channel's type, and no topic is published twice.
  void resolve_dds(ResolvedGraph& graph) {
    const DdsSpec& dds = graph_.dds;
    std::vector<std::string> channel_names;
    for (std::size_t c = 0; c < graph.channels.size(); ++c)
      channel_names.push_back(graph.channel_name(static_cast<int>(c)));
    const std::string prefix =
        dds.robot_namespace.empty() ? "rt/" : "rt/" + dds.robot_namespace + "/";
    std::map<std::string, SourceLocation> seen;
    if (dds.health_rate_hz > 0.0) {
      seen.emplace(prefix + "health", dds.location);
      seen.emplace(prefix + "dds_health", dds.location);
    }
    for (const DdsTopicSpec& spec : dds.publish) {
      const auto found = std::find(channel_names.begin(), channel_names.end(), spec.channel);
      if (found == channel_names.end()) {
        diagnostics_.error(spec.channel_location,
                           fmt::format("dds publishes '{}', which is not a channel of this "
                                       "graph{}",
                                       spec.channel, did_you_mean(spec.channel, channel_names)));
        continue;
      }
      ResolvedDdsTopic topic;
      topic.channel = static_cast<int>(found - channel_names.begin());
      topic.topic = prefix + spec.topic;
      const std::string_view type = at(graph.channels, topic.channel).type->name;
      const auto twin = dds::default_ros_type(type);
      topic.profile = spec.profile.value_or(twin || !spec.ros_type.empty() ? DdsProfile::kRos2
                                                                           : DdsProfile::kOmniflow);
      if (topic.profile == DdsProfile::kRos2) {
        if (!twin) {
          diagnostics_.error(spec.profile_location,
                             fmt::format("'{}' carries {}, which has no ROS 2 twin: publish it "
                                         "with profile: omniflow",
                                         spec.channel, type));
          continue;
        }
        topic.ros_type = spec.ros_type.empty() ? std::string(*twin) : spec.ros_type;
        if (!dds::is_ros_twin(type, topic.ros_type)) {
          std::vector<std::string> choices;
          for (const auto& row : dds::kRosTwins) {
            if (row.omniflow_type == type) choices.emplace_back(row.ros_type);
          }
          diagnostics_.error(
              spec.profile_location,
              fmt::format("'{}' ({}) cannot be published as {}; it can be: {}", spec.channel, type,
                          topic.ros_type, fmt::join(choices, ", ")));
          continue;
        }
      } else if (!spec.ros_type.empty()) {
        diagnostics_.error(spec.profile_location,
                           "ros_type is for profile ros2; the omniflow profile publishes the "
                           "channel's own type");
        continue;
      }
      if (spec.rate_hz > 0.0) {
        topic.min_interval_ns = static_cast<std::int64_t>(std::llround(1e9 / spec.rate_hz));
      }
      const bool latched = dds::is_latched_by_default(type);
      topic.reliability =
          spec.reliability.value_or(latched || spec.durability == DdsDurability::kTransientLocal
                                        ? DdsReliability::kReliable
                                        : DdsReliability::kBestEffort);
      topic.durability = spec.durability.value_or(
          latched && topic.reliability == DdsReliability::kReliable ? DdsDurability::kTransientLocal
                                                                    : DdsDurability::kVolatile);
      topic.depth = spec.depth > 0 ? spec.depth : 1;
      topic.queue_bytes = spec.queue_bytes > 0
                              ? spec.queue_bytes
                              : (dds::is_bulk(type) ? std::size_t{32} << 20 : std::size_t{1} << 20);
      if (auto [it, fresh] = seen.emplace(topic.topic, spec.topic_location); !fresh) {
        diagnostics_.error(spec.topic_location,
                           fmt::format("topic '{}' is published twice (also at line {})",
                                       topic.topic, it->second.line));
        continue;
      }
      graph.dds_topics.push_back(std::move(topic));
    }
  }

  /// Nodes in execution order, one channel per output port (in node order, then port order).
  ResolvedGraph build(const std::vector<int>& order) {
    ResolvedGraph out;
    out.spec = graph_;
    out.base_period_ns = base_period_ns_;
    out.duration_ticks =
        static_cast<std::int64_t>(std::llround(scheduler().duration_s * scheduler().base_rate_hz));
    std::vector<int> position(order.size());
    for (int k = 0; k < static_cast<int>(order.size()); ++k)
      at(position, at(order, k)) = k;
    for (int index : order)
      out.nodes.push_back(std::move(at(nodes_, index)));
    for (int k = 0; k < static_cast<int>(out.nodes.size()); ++k) {
      ResolvedNode& node = at(out.nodes, k);
      for (std::size_t o = 0; o < node.outputs.size(); ++o) {
        node.outputs[o] = static_cast<int>(out.channels.size());
        out.channels.push_back({k,
                                node.output_declarations[o]->name,
                                find_message_type(node.output_declarations[o]->type_name),
                                {}});
      }
    }
    for (const auto& e : edges_) {
      const int to = at(position, e.to_node);
      const int channel = at(at(out.nodes, at(position, e.from_node)).outputs, e.from_output);
      auto& input = at(at(out.nodes, to).inputs, e.to_input);
      input.channel = channel;
      input.delayed = e.delay;
      at(out.channels, channel).readers.push_back({to, e.to_input});
    }
    // Readers in execution order, so triggers and observers see a fixed order.
    for (auto& channel : out.channels) {
      std::sort(channel.readers.begin(), channel.readers.end(),
                [](const ChannelReader& a, const ChannelReader& b) {
                  return std::pair{a.node, a.input} < std::pair{b.node, b.input};
                });
    }
    return out;
  }

  const GraphSpec& graph_;
  PluginRegistry& registry_;
  Diagnostics& diagnostics_;
  std::vector<std::string> node_names_;
  std::vector<const LoadedPlugin*> plugins_;  ///< Per node in file order; nullptr if unknown.
  std::vector<ResolvedNode> nodes_;           ///< Per node in file order.
  std::vector<Edge> edges_;
  std::map<std::pair<int, int>, const ConnectionSpec*> connected_inputs_;
  std::set<std::pair<int, int>> written_inputs_;  ///< Inputs a connection names, valid or not.
  std::int64_t base_period_ns_ = 0;
};

}  // namespace

std::optional<ResolvedGraph> resolve_graph(const GraphSpec& graph, PluginRegistry& registry,
                                           Diagnostics& diagnostics) {
  return Resolver(graph, registry, diagnostics).resolve();
}

LoadedGraph load_graph(const std::filesystem::path& file, const std::vector<std::string>& overrides,
                       Diagnostics& diagnostics) {
  LoadedGraph loaded;
  auto spec = parse_graph_file(file, diagnostics);
  if (!spec) return loaded;
  for (const auto& assignment : overrides)
    apply_override(*spec, assignment, diagnostics);
  loaded.registry = std::make_unique<PluginRegistry>(
      PluginRegistry::discover(plugin_search_path(spec->plugin_path)));
  for (const auto& problem : loaded.registry->problems()) {
    diagnostics.warning({}, "plugin not loaded: " + problem);
  }
  // Structural errors make plugin checks noisy but still useful: run them and show everything.
  loaded.graph = resolve_graph(*spec, *loaded.registry, diagnostics);
  if (diagnostics.has_errors()) loaded.graph.reset();
  return loaded;
}

std::string to_dot(const ResolvedGraph& graph) {
  std::string dot =
      "digraph omniflow {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n";
  const double base_rate = graph.spec.scheduler.base_rate_hz;
  for (const auto& node : graph.nodes) {
    const std::string timing =
        node.period_ticks > 0
            ? fmt::format("{:g} Hz", base_rate / static_cast<double>(node.period_ticks))
            : fmt::format(
                  "on {}",
                  node.inputs[static_cast<std::size_t>(node.trigger_input)].declaration->name);
    const std::string deadline =
        node.is_synchronous()
            ? "synchronous"
            : fmt::format("deadline {:g} ms",
                          1e3 * static_cast<double>(node.deadline_ticks) / base_rate);
    dot += fmt::format("  \"{}\" [label=\"{}\\n{}\\n{}, {}\"{}];\n", node.name, node.name,
                       node.plugin_name, timing, deadline,
                       node.is_synchronous() ? ", style=rounded" : "");
  }
  for (std::size_t c = 0; c < graph.channels.size(); ++c) {
    const auto& channel = graph.channels[c];
    for (const auto& reader : channel.readers) {
      const auto& to = graph.nodes[static_cast<std::size_t>(reader.node)];
      const auto& input = to.inputs[static_cast<std::size_t>(reader.input)];
      dot += fmt::format("  \"{}\" -> \"{}\" [label=\"{} -> {}\\n{}\"{}];\n",
                         graph.nodes[static_cast<std::size_t>(channel.producer)].name, to.name,
                         channel.port, input.declaration->name, channel.type->name,
                         input.delayed ? ", style=dashed" : "");
    }
  }
  dot += "}\n";
  return dot;
}

}  // namespace omniflow
