#include "monitor.hpp"

#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "omniflow/dds/reader.hpp"
#include "omniflow/messages.hpp"

namespace omniflow::cli {
namespace {

using omniflow::RemoteCommandKind;

constexpr int kOk = 0;
constexpr int kFailed = 1;  ///< No such topic, or no data within the wait
constexpr int kUsage = 2;

/// "odom" -> "rt/<namespace>/odom"; "/robot1/odom" -> "rt/robot1/odom"; "rt/..." as it is.
std::string dds_topic_name(const std::string& topic, const std::string& robot_namespace) {
  if (topic.starts_with("rt/")) return topic;
  if (topic.starts_with("/")) return "rt" + topic;
  return robot_namespace.empty() ? "rt/" + topic : "rt/" + robot_namespace + "/" + topic;
}

/// The ROS 2 form of a DDS topic name, for display: "rt/robot1/odom" -> "/robot1/odom".
std::string ros_topic_name(const std::string& dds_topic) {
  return dds_topic.starts_with("rt/") ? dds_topic.substr(2) : dds_topic;
}

std::string display_type(const std::string& dds_type) {
  const std::string ros = dds::ros_type_of_dds_name(dds_type);
  return ros.empty() ? dds_type : ros;
}

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// Waits for the topic's writer to be discovered: its type and QoS decide the reader's.
std::optional<dds::DiscoveredTopic> find_topic(dds_entity_t participant, const std::string& name,
                                               double wait_s) {
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(wait_s * 1e9);
  do {
    for (auto& topic : dds::discover_topics(participant, 0.2)) {
      if (topic.topic == name) return topic;
    }
  } while (realtime_ns() < end);
  return std::nullopt;
}

int command_list(dds_entity_t participant, const MonitorOptions& options) {
  const auto topics = dds::discover_topics(participant, options.wait_s);
  if (topics.empty()) {
    fmt::print(stderr, "monitor: no topics on DDS domain {} within {:g} s\n", options.domain_id,
               options.wait_s);
    return kFailed;
  }
  // Rates: every known topic read for a moment, at its writer's QoS.
  fmt::print("{:<26} {:<34} {:<16} {:<36} {:>8}\n", "topic (ROS 2 name)", "type", "robot", "qos",
             "rate Hz");
  std::vector<std::unique_ptr<dds::TopicReader>> readers;
  for (const auto& t : topics) {
    readers.push_back(t.known_type
                          ? std::make_unique<dds::TopicReader>(participant, t.topic, t.type,
                                                               t.reliable, t.transient_local, 64)
                          : nullptr);
  }
  std::vector<std::size_t> counts(topics.size(), 0);
  const double window_s = 1.0;
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(window_s * 1e9);
  while (realtime_ns() < end) {
    for (std::size_t k = 0; k < readers.size(); ++k) {
      if (!readers[k]) continue;
      const auto samples = readers[k]->take(0.0);
      counts[k] += samples.size();
    }
    struct timespec pause {
      0, 5'000'000
    };
    nanosleep(&pause, nullptr);
  }
  for (std::size_t k = 0; k < topics.size(); ++k) {
    const auto& t = topics[k];
    const std::string qos =
        fmt::format("{}, {}, depth {}", t.reliable ? "reliable" : "best-effort",
                    t.transient_local ? "transient-local" : "volatile", t.depth);
    std::string robot =
        t.participant.starts_with("omniflow/") ? t.participant.substr(9) : t.participant;
    // A transient-local writer's samples are its history, not a stream: no rate.
    const std::string rate = !t.known_type ? std::string("?")
                             : t.transient_local
                                 ? std::string("latched")
                                 : fmt::format("{:.1f}", static_cast<double>(counts[k]) / window_s);
    fmt::print("{:<26} {:<34} {:<16} {:<36} {:>8}\n", ros_topic_name(t.topic), display_type(t.type),
               robot.empty() ? "-" : robot, qos, rate);
  }
  return kOk;
}

int command_echo(dds_entity_t participant, const MonitorOptions& options,
                 const std::atomic<bool>& stop) {
  const std::string name = dds_topic_name(options.topic, options.robot_namespace);
  const auto topic = find_topic(participant, name, options.wait_s);
  if (!topic) {
    fmt::print(stderr, "monitor: no writer of {} on DDS domain {} within {:g} s\n", name,
               options.domain_id, options.wait_s);
    return kFailed;
  }
  if (!topic->known_type) {
    fmt::print(stderr, "monitor: {} carries {}, a type this build cannot decode\n", name,
               topic->type);
    return kFailed;
  }
  dds::TopicReader reader(participant, name, topic->type, topic->reliable, topic->transient_local,
                          64);
  int printed = 0;
  std::int64_t last_data = realtime_ns();
  while (!stop.load() && (options.count == 0 || printed < options.count)) {
    const auto samples = reader.take(0.1);
    if (samples.empty() &&
        realtime_ns() - last_data > static_cast<std::int64_t>(options.wait_s * 1e9)) {
      fmt::print(stderr, "monitor: no sample on {} for {:g} s ({} printed)\n", name, options.wait_s,
                 printed);
      return printed > 0 && options.count == 0 ? kOk : kFailed;
    }
    for (const auto& sample : samples) {
      last_data = realtime_ns();
      if (options.raw) {
        fmt::print("{:02x}\n---\n", fmt::join(sample.cdr, " "));
      } else {
        const auto text = dds::sample_to_text(topic->type, sample.cdr, options.max_elements);
        fmt::print("{}---\n", text.value_or("(undecodable)\n"));
      }
      std::fflush(stdout);
      if (++printed == options.count) break;
    }
  }
  return kOk;
}

int command_hz(dds_entity_t participant, const MonitorOptions& options,
               const std::atomic<bool>& stop) {
  const std::string name = dds_topic_name(options.topic, options.robot_namespace);
  const auto topic = find_topic(participant, name, options.wait_s);
  if (!topic || !topic->known_type) {
    fmt::print(stderr, "monitor: no readable writer of {} on DDS domain {} within {:g} s\n", name,
               options.domain_id, options.wait_s);
    return kFailed;
  }
  dds::TopicReader reader(participant, name, topic->type, topic->reliable, topic->transient_local,
                          256);
  reader.take(0.0);  // a transient-local history is not a rate
  std::vector<std::int64_t> arrivals;
  const std::int64_t start = realtime_ns();
  const std::int64_t end = start + static_cast<std::int64_t>(options.seconds * 1e9);
  std::int64_t next_report = start + 1'000'000'000;
  while (!stop.load() && realtime_ns() < end) {
    for (const auto& sample : reader.take(0.05))
      arrivals.push_back(sample.received_ns);
    if (realtime_ns() >= next_report) {
      next_report += 1'000'000'000;
      const double elapsed = static_cast<double>(realtime_ns() - start) * 1e-9;
      fmt::print("{}: {} samples in {:.1f} s, {:.1f} Hz\n", ros_topic_name(name), arrivals.size(),
                 elapsed, static_cast<double>(arrivals.size()) / elapsed);
      std::fflush(stdout);
    }
  }
  if (arrivals.size() < 2) {
    fmt::print(stderr, "monitor: {} sample(s) on {} in {:g} s: no rate\n", arrivals.size(), name,
               options.seconds);
    return kFailed;
  }
  std::vector<double> gaps;
  for (std::size_t k = 1; k < arrivals.size(); ++k)
    gaps.push_back(static_cast<double>(arrivals[k] - arrivals[k - 1]) * 1e-9);
  double mean = 0.0;
  for (double g : gaps)
    mean += g;
  mean /= static_cast<double>(gaps.size());
  double variance = 0.0;
  for (double g : gaps)
    variance += (g - mean) * (g - mean);
  variance /= static_cast<double>(gaps.size());
  fmt::print(
      "average rate: {:.3f} Hz\n  min: {:.4f} s max: {:.4f} s std dev: {:.5f} s window: {}\n",
      1.0 / mean, *std::min_element(gaps.begin(), gaps.end()),
      *std::max_element(gaps.begin(), gaps.end()), std::sqrt(variance), arrivals.size());
  return kOk;
}

/// Sends one RemoteRequest and waits for the robot's CommandStatus: 0 accepted, 1 refused or
/// no answer.
int command_remote(dds_entity_t participant, const MonitorOptions& options,
                   RemoteCommandKind kind) {
  if (options.robot_namespace.empty()) {
    fmt::print(stderr, "monitor: name the robot with --namespace (its graph's dds.namespace)\n");
    return kUsage;
  }
  const std::string prefix = "rt/" + options.robot_namespace + "/";
  dds::TopicReader answers(participant, prefix + "command_status", "omniflow::CommandStatus", true,
                           false, 64);
  dds::TopicWriter requests(participant, prefix + "command", "omniflow::RemoteRequest",
                            dds::WriterQos{true, false, 16});
  // Both ends matched before the request goes out: a volatile sample sent earlier reaches no
  // one, and an answer sent before the reader matched would be lost.
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(options.wait_s * 1e9);
  while ((answers.matched_writers() == 0 || requests.matched_readers() == 0) &&
         realtime_ns() < end) {
    struct timespec pause {
      0, 10'000'000
    };
    nanosleep(&pause, nullptr);
  }
  if (answers.matched_writers() == 0 || requests.matched_readers() == 0) {
    fmt::print(stderr,
               "monitor: no robot '{}' on DDS domain {} (nothing reads {}command within {:g} s; "
               "`omniflow monitor list` shows the robots)\n",
               options.robot_namespace, options.domain_id, prefix, options.wait_s);
    return kFailed;
  }
  RemoteRequest request;
  request.header = {realtime_ns() - static_cast<std::int64_t>(options.stamp_age_s * 1e9), 0,
                    Frame::kWorld};
  request.robot = options.robot_namespace;
  // Unique enough between monitors: the answer is matched on it.
  request.request_id = static_cast<std::uint32_t>(getpid()) * 7919U +
                       static_cast<std::uint32_t>(realtime_ns() / 1'000'000);
  request.kind = kind;
  request.x_m = options.goal_x_m;
  request.z_m = options.goal_z_m;
  request.theta_rad = options.goal_theta_rad;
  requests.write(request);
  while (realtime_ns() < end + static_cast<std::int64_t>(options.wait_s * 1e9)) {
    for (const auto& sample : answers.take(0.1)) {
      const auto status = dds::decode<CommandStatus>(sample.cdr);
      if (status.request_id != request.request_id || status.robot != request.robot) continue;
      fmt::print("{}: {}\n", options.robot_namespace, status.reason);
      return status.accepted ? kOk : kFailed;
    }
  }
  fmt::print(stderr, "monitor: robot '{}' did not answer request {} within {:g} s\n",
             options.robot_namespace, request.request_id, options.wait_s);
  return kFailed;
}

}  // namespace

CLI::App* add_monitor_command(CLI::App& app, MonitorOptions& options) {
  auto* monitor = app.add_subcommand(
      "monitor", "Watch robots on DDS from another process or machine (no graph file needed)");
  monitor->require_subcommand(1);
  monitor->add_option("--domain", options.domain_id, "DDS domain id (default 0)")
      ->check(CLI::Range(0, 232));
  monitor
      ->add_option("--config", options.config,
                   "Cyclone DDS XML (default: CYCLONEDDS_URI, else Cyclone's defaults)")
      ->check(CLI::ExistingFile);
  monitor->add_option("--namespace", options.robot_namespace,
                      "Robot namespace for relative topic names");
  // Subcommands pass --domain, --config and --namespace up to here, wherever they are written.
  monitor->fallthrough();
  auto* list = monitor->add_subcommand("list", "Robots, topics, types, QoS and rates");
  list->add_option("--wait", options.wait_s, "Discovery time, s (default 2)")
      ->check(CLI::Range(0.1, 600.0));
  auto* echo = monitor->add_subcommand("echo", "Print a topic's samples, field by field");
  echo->add_option("topic", options.topic, "Topic: odom, /robot1/odom or rt/robot1/odom")
      ->required();
  echo->add_option("--count,-n", options.count, "Samples to print (default 1; 0: until Ctrl-C)")
      ->check(CLI::Range(0, 1 << 30));
  echo->add_option("--wait", options.wait_s, "Longest wait for the topic and for data, s")
      ->check(CLI::Range(0.1, 600.0));
  echo->add_option("--max-elements", options.max_elements, "Sequence elements shown (default 8)");
  echo->add_flag("--raw", options.raw, "The CDR bytes in hex instead of fields");
  auto* hz = monitor->add_subcommand("hz", "Measure a topic's rate");
  hz->add_option("topic", options.topic, "Topic: odom, /robot1/odom or rt/robot1/odom")->required();
  hz->add_option("--seconds", options.seconds, "How long to measure, s (default 5)")
      ->check(CLI::Range(0.5, 3600.0));
  hz->add_option("--wait", options.wait_s, "Longest wait for the topic, s")
      ->check(CLI::Range(0.1, 600.0));
  auto* goal = monitor->add_subcommand(
      "goal", "Send the robot (--namespace) to X Z [THETA] (world frame, m and rad)");
  goal->add_option("x", options.goal_x_m, "x, m (world frame)")->required();
  goal->add_option("z", options.goal_z_m, "z, m (world frame)")->required();
  goal->add_option("theta", options.goal_theta_rad, "Heading at the goal, rad (default 0)");
  auto* cancel = monitor->add_subcommand("cancel", "Give the robot's active goal up");
  auto* stop = monitor->add_subcommand("stop", "Wheels to zero now, until resume");
  auto* resume = monitor->add_subcommand("resume", "Drive on after a stop");
  for (auto* sub : {list, echo, hz, goal, cancel, stop, resume}) {
    sub->fallthrough();
    if (sub == goal || sub == cancel || sub == stop || sub == resume) {
      sub->add_option("--wait", options.wait_s, "Longest wait for the robot and its answer, s")
          ->check(CLI::Range(0.1, 600.0));
      sub->add_option("--stamp-age", options.stamp_age_s,
                      "Stamp the request this many seconds in the past (to test a robot's "
                      "staleness check; default 0)")
          ->check(CLI::Range(-3600.0, 3600.0));
    }
  }
  return monitor;
}

int run_monitor(const CLI::App& monitor, const MonitorOptions& options,
                const std::atomic<bool>& stop) {
  dds::Entity participant;
  try {
    participant = dds::create_participant(options.domain_id, options.config, "omniflow-monitor");
  } catch (const dds::DdsError& e) {
    fmt::print(stderr, "monitor: {}\n", e.what());
    return kFailed;
  }
  const auto* list = monitor.get_subcommand("list");
  const auto* echo = monitor.get_subcommand("echo");
  const auto* hz = monitor.get_subcommand("hz");
  if (list->parsed()) return command_list(participant.get(), options);
  if (echo->parsed()) return command_echo(participant.get(), options, stop);
  if (hz->parsed()) return command_hz(participant.get(), options, stop);
  const std::pair<const char*, RemoteCommandKind> remote[] = {
      {"goal", RemoteCommandKind::kGoal},
      {"cancel", RemoteCommandKind::kCancel},
      {"stop", RemoteCommandKind::kStop},
      {"resume", RemoteCommandKind::kResume}};
  for (const auto& [name, kind] : remote) {
    if (monitor.get_subcommand(name)->parsed()) {
      try {
        return command_remote(participant.get(), options, kind);
      } catch (const std::exception& e) {
        fmt::print(stderr, "monitor: {}\n", e.what());
        return kFailed;
      }
    }
  }
  return kUsage;
}

}  // namespace omniflow::cli
