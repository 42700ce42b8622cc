#include "monitor.hpp"

#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "omniflow/dds/reader.hpp"
#include "omniflow/dds/ros2_conversions.hpp"
#include "omniflow/dds/ros2_messages.hpp"
#include "omniflow/messages.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace omniflow::cli {
namespace {

using omniflow::RemoteCommandKind;
namespace ros2 = omniflow::ros2;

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

/// Everything discovered, once `wanted` is among it or wait_s has passed.
std::vector<dds::DiscoveredTopic> discover_until(dds_entity_t participant,
                                                 const std::string& wanted, double wait_s) {
  std::vector<dds::DiscoveredTopic> topics;
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(wait_s * 1e9);
  do {
    topics = dds::discover_topics(participant, 0.3);
  } while (std::none_of(topics.begin(), topics.end(),
                        [&](const auto& t) { return t.topic == wanted; }) &&
           realtime_ns() < end);
  return topics;
}

/// The latest sample of one topic of a robot, read at its writer's QoS; empty until there is one.
class Latest final {
 public:
  Latest(dds_entity_t participant, const std::vector<dds::DiscoveredTopic>& topics,
         const std::string& name) {
    for (const auto& t : topics) {
      if (t.topic != name || !t.known_type) continue;
      type_ = t.type;
      reader_ = std::make_unique<dds::TopicReader>(participant, name, t.type, t.reliable,
                                                   t.transient_local, 64);
      break;
    }
  }
  /// Takes what arrived and keeps the latest; returns all of it (health: one per node).
  std::vector<dds::ReceivedSample> update() {
    if (!reader_) return {};
    auto samples = reader_->take(0.0);
    if (samples.empty()) return samples;
    last_ = samples.back().cdr;
    received_ns_ = samples.back().received_ns;
    count_ += samples.size();
    return samples;
  }
  bool present() const { return reader_ != nullptr; }
  bool has_data() const { return !last_.empty(); }
  const std::string& type() const { return type_; }
  template <class T>
  std::optional<T> get() const {
    if (last_.empty()) return std::nullopt;
    try {
      return dds::decode<T>(last_);
    } catch (const std::exception&) {
      return std::nullopt;
    }
  }
  std::size_t count() const { return count_; }
  std::int64_t age_ns(std::int64_t now) const { return last_.empty() ? -1 : now - received_ns_; }

 private:
  std::unique_ptr<dds::TopicReader> reader_;
  std::string type_;
  std::vector<std::uint8_t> last_;
  std::int64_t received_ns_ = 0;
  std::size_t count_ = 0;
};

std::string_view tracking_name(TrackingState state) {
  switch (state) {
    case TrackingState::kIdle:
      return "idle";
    case TrackingState::kTranslating:
      return "translating";
    case TrackingState::kRotating:
      return "rotating";
    case TrackingState::kGoalReached:
      return "goal reached";
    case TrackingState::kReplanRequested:
      return "re-plan requested";
    case TrackingState::kNoPath:
      return "no path";
    case TrackingState::kStopped:
      return "STOPPED (remote)";
  }
  return "?";
}

std::string_view node_state_name(NodeState state) {
  switch (state) {
    case NodeState::kUnconfigured:
      return "unconfigured";
    case NodeState::kConfigured:
      return "configured";
    case NodeState::kRunning:
      return "running";
    case NodeState::kStopped:
      return "stopped";
    case NodeState::kFailed:
      return "FAILED";
  }
  return "?";
}

/// One frame of the dashboard, from the latest samples.
std::string dashboard_frame(const std::string& robot, Latest& odom, Latest& goal, Latest& tracking,
                            Latest& plan, Latest& mission,
                            std::map<std::string, NodeHealth>& health,
                            const std::map<std::uint32_t, DdsTopicHealth>& topics,
                            std::int64_t now) {
  std::string out = fmt::format("omniflow monitor dashboard: robot '{}'\n\n", robot);
  if (const auto o = odom.get<ros2::Odometry>()) {
    const auto yaw = dds::yaw_of(o->pose.pose.orientation);
    const double speed = std::hypot(o->twist.twist.linear.x, o->twist.twist.linear.y);
    out += fmt::format(
        "pose      x {:8.3f} m   z {:8.3f} m   theta {:7.2f} deg   (t = {:.2f} s, {:.0f} ms ago)\n"
        "speed     {:6.3f} m/s   turn {:6.2f} deg/s   sigma(x, z) {:.3f}, {:.3f} m\n",
        o->pose.pose.position.x, o->pose.pose.position.y, yaw.yaw_rad * 180.0 / 3.14159265358979,
        static_cast<double>(dds::stamp_ns_of(o->header.stamp)) * 1e-9,
        static_cast<double>(odom.age_ns(now)) * 1e-6, speed,
        o->twist.twist.angular.z * 180.0 / 3.14159265358979, std::sqrt(o->pose.covariance[0]),
        std::sqrt(o->pose.covariance[7]));
  } else {
    out += odom.present() ? "pose      (no sample yet)\n" : "pose      (no odom topic)\n";
  }
  if (const auto g = goal.get<ros2::PoseStamped>()) {
    out += fmt::format("goal      x {:8.3f} m   z {:8.3f} m\n", g->pose.position.x,
                       g->pose.position.y);
  } else {
    out += "goal      none\n";
  }
  if (const auto m = mission.get<MissionStatus>()) {
    const char* state = m->state == MissionState::kActive ? "active"
                        : m->state == MissionState::kDone ? "done"
                                                          : "waiting for a goal";
    out += fmt::format("mission   {}: goal {} of {}, {} reached, {} given up", state,
                       m->goal_number, m->goals_total, m->goals_reached, m->goals_given_up);
    if (m->state == MissionState::kActive) {
      out +=
          fmt::format(", {:.1f} s on this goal, {} re-plan(s)", m->goal_elapsed_s, m->goal_replans);
    }
    out += "\n";
  }
  if (const auto t = tracking.get<TrackingStatus>()) {
    out += fmt::format(
        "tracking  {}   waypoint {}   {:.2f} m to it   cross-track {:.3f} m   re-plans {}\n",
        tracking_name(t->state), t->waypoint_index, t->distance_to_target_m, t->cross_track_error_m,
        t->replan_requests);
  }
  if (const auto p = plan.get<ros2::Path>()) {
    out += fmt::format("plan      {} poses\n", p->poses.size());
  }
  out += fmt::format("\n{:<20} {:<12} {:>10} {:>10} {:>10} {:>10} {:>8}\n", "node", "state",
                     "rate Hz", "p50 us", "p99 us", "max us", "misses");
  std::uint64_t misses = 0;
  for (const auto& [index_name, h] : health) {
    misses += h.deadline_misses;
    out += fmt::format("{:<20} {:<12} {:>10.1f} {:>10.1f} {:>10.1f} {:>10.1f} {:>8}\n", h.node_name,
                       node_state_name(h.state), h.rate_hz,
                       static_cast<double>(h.execution_p50_ns) * 1e-3,
                       static_cast<double>(h.execution_p99_ns) * 1e-3,
                       static_cast<double>(h.execution_max_ns) * 1e-3, h.deadline_misses);
  }
  if (health.empty()) out += "(no health yet: it comes once a second)\n";
  out += fmt::format("\ndeadline misses, all nodes: {}\n", misses);
  if (!topics.empty()) {
    out += fmt::format("\n{:<28} {:>10} {:>10} {:>8} {:>7} {:>16}\n", "DDS topic", "queued",
                       "written", "dropped", "failed", "tick->write us");
    for (const auto& [index, t] : topics) {
      out += fmt::format(
          "{:<28} {:>10} {:>10} {:>8} {:>7} {:>16}\n", t.topic, t.queued, t.written, t.dropped,
          t.failed,
          t.handoff_p50_ns > 0
              ? fmt::format("{:.0f}/{:.0f}", t.handoff_p50_ns * 1e-3, t.handoff_p99_ns * 1e-3)
              : std::string("-"));
    }
  }
  return out;
}

int command_dashboard(dds_entity_t participant, const MonitorOptions& options,
                      const std::atomic<bool>& stop) {
  if (options.robot_namespace.empty()) {
    fmt::print(stderr, "monitor: name the robot with --namespace (`monitor list` shows them)\n");
    return kUsage;
  }
  const std::string prefix = "rt/" + options.robot_namespace + "/";
  const auto topics = discover_until(participant, prefix + "health", options.wait_s);
  Latest odom(participant, topics, prefix + "odom");
  Latest goal(participant, topics, prefix + "goal");
  Latest tracking(participant, topics, prefix + "tracking");
  Latest plan(participant, topics, prefix + "plan");
  Latest health_topic(participant, topics, prefix + "health");
  Latest mission(participant, topics, prefix + "mission");
  Latest dds_health_topic(participant, topics, prefix + "dds_health");
  if (!health_topic.present() && !odom.present()) {
    fmt::print(stderr, "monitor: no robot '{}' on DDS domain {} within {:g} s\n",
               options.robot_namespace, options.domain_id, options.wait_s);
    return kFailed;
  }
  std::map<std::string, NodeHealth> health;  // keyed by index, so execution order
  std::map<std::uint32_t, DdsTopicHealth> dds_topics;
  std::int64_t health_since_ns = 0;
  const bool terminal = isatty(STDOUT_FILENO) != 0 && !options.once;
  const std::int64_t first_frame_by =
      realtime_ns() + static_cast<std::int64_t>(options.wait_s * 1e9);
  while (!stop.load()) {
    odom.update();
    goal.update();
    tracking.update();
    plan.update();
    mission.update();
    // Every health sample, not the latest only: one per node, once a second.
    for (const auto& sample : health_topic.update()) {
      try {
        const auto h = dds::decode<NodeHealth>(sample.cdr);
        health[fmt::format("{:04}", h.node_index)] = h;
        if (health_since_ns == 0) health_since_ns = sample.received_ns;
      } catch (const std::exception&) {
      }
    }
    for (const auto& sample : dds_health_topic.update()) {
      try {
        const auto t = dds::decode<DdsTopicHealth>(sample.cdr);
        dds_topics[t.topic_index] = t;
      } catch (const std::exception&) {
      }
    }
    const std::int64_t now = realtime_ns();
    // A whole round of health (every node) is in once 0.2 s have passed since its first.
    const bool ready =
        odom.has_data() && health_since_ns > 0 && now - health_since_ns > 200'000'000;
    if (options.once && (ready || now > first_frame_by)) {
      fmt::print("{}", dashboard_frame(options.robot_namespace, odom, goal, tracking, plan, mission,
                                       health, dds_topics, now));
      return ready ? kOk : kFailed;
    }
    if (!options.once) {
      // A terminal is redrawn in place; a pipe gets one frame a second.
      fmt::print("{}{}", terminal ? "\x1b[H\x1b[2J" : "---\n",
                 dashboard_frame(options.robot_namespace, odom, goal, tracking, plan, mission,
                                 health, dds_topics, now));
      std::fflush(stdout);
    }
    struct timespec pause {
      terminal ? 0 : 1, terminal ? 250'000'000 : 0
    };
    nanosleep(&pause, nullptr);
  }
  return kOk;
}

/// The robot's map, plan, pose and goal from live DDS data, drawn into a PNG.
int command_snapshot(dds_entity_t participant, const MonitorOptions& options) {
  if (options.robot_namespace.empty()) {
    fmt::print(stderr, "monitor: name the robot with --namespace\n");
    return kUsage;
  }
  const std::string prefix = "rt/" + options.robot_namespace + "/";
  const auto topics = discover_until(participant, prefix + "map", options.wait_s);
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(options.wait_s * 1e9);
  Latest map(participant, topics, prefix + "map");
  Latest plan(participant, topics, prefix + "plan");
  Latest odom(participant, topics, prefix + "odom");
  Latest goal(participant, topics, prefix + "goal");
  if (!map.present()) {
    fmt::print(stderr, "monitor: robot '{}' publishes no map (rt/{}/map) within {:g} s\n",
               options.robot_namespace, options.robot_namespace, options.wait_s);
    return kFailed;
  }
  while (realtime_ns() < end + static_cast<std::int64_t>(options.wait_s * 1e9)) {
    map.update();
    plan.update();
    odom.update();
    goal.update();
    // The plan and goal are waited for too, until the first wait is over: a slow machine (the
    // sanitizer build) delivers the map and pose well before the goal, and a robot with no goal
    // never sends one.
    const auto ready = [](const Latest& topic) { return topic.has_data() || !topic.present(); };
    const bool optional_ready = (ready(plan) && ready(goal)) || realtime_ns() > end;
    if (map.has_data() && ready(odom) && optional_ready) break;
    struct timespec pause {
      0, 20'000'000
    };
    nanosleep(&pause, nullptr);
  }
  const auto grid = map.get<ros2::OccupancyGrid>();
  if (!grid || grid->info.width == 0 || grid->info.height == 0) {
    fmt::print(stderr, "monitor: no map sample from robot '{}'\n", options.robot_namespace);
    return kFailed;
  }
  const int scale = std::max(1, static_cast<int>(std::ceil(900.0 / grid->info.width)));
  const int width = static_cast<int>(grid->info.width) * scale;
  const int height = static_cast<int>(grid->info.height) * scale;
  cv::Mat canvas(height, width, CV_8UC3);
  for (std::uint32_t r = 0; r < grid->info.height; ++r) {
    for (std::uint32_t c = 0; c < grid->info.width; ++c) {
      const std::int8_t v = grid->data[static_cast<std::size_t>(r) * grid->info.width + c];
      const cv::Scalar colour = v < 0     ? cv::Scalar(170, 170, 170)
                                : v >= 50 ? cv::Scalar(40, 40, 40)
                                          : cv::Scalar(255, 255, 255);
      // Row 0 of the grid is the smallest y (world z): the bottom of the picture.
      const int y = height - static_cast<int>(r + 1) * scale;
      cv::rectangle(canvas, cv::Rect(static_cast<int>(c) * scale, y, scale, scale), colour,
                    cv::FILLED);
    }
  }
  const double resolution = grid->info.resolution;
  auto pixel = [&](double x, double y) {
    return cv::Point(
        static_cast<int>(std::lround((x - grid->info.origin.position.x) / resolution * scale)),
        height -
            static_cast<int>(std::lround((y - grid->info.origin.position.y) / resolution * scale)));
  };
  if (const auto p = plan.get<ros2::Path>()) {
    for (std::size_t k = 1; k < p->poses.size(); ++k) {
      cv::line(canvas, pixel(p->poses[k - 1].pose.position.x, p->poses[k - 1].pose.position.y),
               pixel(p->poses[k].pose.position.x, p->poses[k].pose.position.y),
               cv::Scalar(220, 120, 0), 2, cv::LINE_AA);
    }
  }
  if (const auto g = goal.get<ros2::PoseStamped>()) {
    cv::drawMarker(canvas, pixel(g->pose.position.x, g->pose.position.y), cv::Scalar(0, 160, 0),
                   cv::MARKER_CROSS, 18, 3);
  }
  if (const auto o = odom.get<ros2::Odometry>()) {
    const auto yaw = dds::yaw_of(o->pose.pose.orientation);
    const cv::Point at = pixel(o->pose.pose.position.x, o->pose.pose.position.y);
    const double length = 0.6 / resolution * scale;
    const cv::Point tip(at.x + static_cast<int>(length * std::cos(yaw.yaw_rad)),
                        at.y - static_cast<int>(length * std::sin(yaw.yaw_rad)));
    cv::circle(canvas, at, std::max(4, static_cast<int>(0.3 / resolution * scale)),
               cv::Scalar(0, 0, 220), 2, cv::LINE_AA);
    cv::arrowedLine(canvas, at, tip, cv::Scalar(0, 0, 220), 2, cv::LINE_AA);
  }
  cv::putText(
      canvas,
      fmt::format("{}: map {}x{} @ {:.2f} m{}{}{}", options.robot_namespace, grid->info.width,
                  grid->info.height, resolution, odom.has_data() ? ", pose" : "",
                  plan.has_data() ? ", plan" : "", goal.has_data() ? ", goal" : ""),
      {8, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 200), 1, cv::LINE_AA);
  if (!cv::imwrite(options.out, canvas)) {
    fmt::print(stderr, "monitor: cannot write {}\n", options.out);
    return kFailed;
  }
  fmt::print("{}: map {}x{} cells{}{}{} -> {}\n", options.robot_namespace, grid->info.width,
             grid->info.height, plan.has_data() ? ", plan" : ", no plan",
             odom.has_data() ? ", pose" : ", no pose", goal.has_data() ? ", goal" : "",
             options.out);
  return kOk;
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
  auto* dashboard = monitor->add_subcommand(
      "dashboard", "A live view of the robot (--namespace): pose, speed, goal, tracking, nodes");
  dashboard->add_flag("--once", options.once, "Print one frame once there is data, and exit");
  dashboard->add_option("--wait", options.wait_s, "Longest wait for the robot, s")
      ->check(CLI::Range(0.1, 600.0));
  auto* snapshot = monitor->add_subcommand(
      "snapshot", "The robot's map, plan, pose and goal from live data, as a PNG");
  snapshot->add_option("--out,-o", options.out, "PNG to write")->required();
  snapshot->add_option("--wait", options.wait_s, "Longest wait for the robot, s")
      ->check(CLI::Range(0.1, 600.0));
  auto* goal = monitor->add_subcommand(
      "goal", "Send the robot (--namespace) to X Z [THETA] (world frame, m and rad)");
  goal->add_option("x", options.goal_x_m, "x, m (world frame)")->required();
  goal->add_option("z", options.goal_z_m, "z, m (world frame)")->required();
  goal->add_option("theta", options.goal_theta_rad, "Heading at the goal, rad (default 0)");
  auto* cancel = monitor->add_subcommand("cancel", "Give the robot's active goal up");
  auto* stop = monitor->add_subcommand("stop", "Wheels to zero now, until resume");
  auto* resume = monitor->add_subcommand("resume", "Drive on after a stop");
  for (auto* sub : {list, echo, hz, dashboard, snapshot, goal, cancel, stop, resume}) {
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
  if (monitor.get_subcommand("dashboard")->parsed())
    return command_dashboard(participant.get(), options, stop);
  if (monitor.get_subcommand("snapshot")->parsed()) {
    try {
      return command_snapshot(participant.get(), options);
    } catch (const std::exception& e) {
      fmt::print(stderr, "monitor: {}\n", e.what());
      return kFailed;
    }
  }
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
