#include "omniflow/dds/publisher.hpp"

#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "omniflow/cdr.hpp"
#include "omniflow/dds_profile.hpp"

namespace omniflow::dds {
namespace {

using Converter = void (*)(const void* message, const RosFrames& frames,
                           std::vector<std::uint8_t>& out);

template <class From, auto Convert>
void convert(const void* message, const RosFrames& frames, std::vector<std::uint8_t>& out) {
  const auto ros = Convert(*static_cast<const From*>(message), frames);
  out.resize(cdr::serialized_size(ros));
  cdr::serialize(ros, out.data());
}

struct ConverterRow {
  std::string_view omniflow_type;
  std::string_view ros_type;
  Converter convert;
};

// One row per entry of kRosTwins (dds_profile.hpp); test_dds.cpp checks they agree.
const ConverterRow kConverters[] = {
    {"omniflow.PlanarPose", "geometry_msgs/msg/PoseStamped",
     &convert<PlanarPose, to_ros_pose_stamped>},
    {"omniflow.FilterState", "nav_msgs/msg/Odometry", &convert<FilterState, to_ros_odometry>},
    {"omniflow.FilterState", "geometry_msgs/msg/PoseWithCovarianceStamped",
     &convert<FilterState, to_ros_pose_with_covariance>},
    {"omniflow.OccupancyGrid", "nav_msgs/msg/OccupancyGrid",
     &convert<OccupancyGrid, to_ros_occupancy_grid>},
    {"omniflow.Path", "nav_msgs/msg/Path", &convert<Path, to_ros_path>},
    {"omniflow.Image", "sensor_msgs/msg/Image", &convert<Image, to_ros_image>},
    {"omniflow.WheelSpeeds", "sensor_msgs/msg/JointState",
     &convert<WheelSpeeds, to_ros_joint_state<WheelSpeeds>>},
    {"omniflow.WheelCommand", "sensor_msgs/msg/JointState",
     &convert<WheelCommand, to_ros_joint_state<WheelCommand>>},
};

Converter find_converter(std::string_view omniflow_type, std::string_view ros_type) {
  for (const auto& row : kConverters) {
    if (row.omniflow_type == omniflow_type && row.ros_type == ros_type) return row.convert;
  }
  return nullptr;
}

/// A polite busy-wait step: tells the core (and a hyperthread sibling) that this is a spin.
void spin_pause() {
#if defined(__x86_64__) || defined(__i386__)
  for (int k = 0; k < 4; ++k)
    __builtin_ia32_pause();
#else
  std::this_thread::yield();
#endif
}

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace

bool has_ros_converter(std::string_view omniflow_type, std::string_view ros_type) {
  return find_converter(omniflow_type, ros_type) != nullptr;
}

// ---------------------------------------------------------------------------------------------
struct Publisher::Topic {
  Topic(std::size_t ring_bytes) : ring(ring_bytes) {}
  std::string name;
  std::string channel_name;
  const MessageTypeInfo* type = nullptr;
  const dds_topic_descriptor_t* descriptor = nullptr;
  Converter convert = nullptr;
  std::int64_t min_interval_ns = 0;
  std::int64_t next_due_ns = std::numeric_limits<std::int64_t>::min();
  std::unique_ptr<TopicWriter> writer;
  MessageRing ring;
  std::size_t lane = 0;
  std::atomic<std::uint64_t> queued{0}, dropped{0}, written{0}, failed{0};
  DurationHistogram handoff;  ///< written by its lane's thread; read after finish()
  // Publisher thread only:
  std::unique_ptr<ChannelStorage> decoded;
  std::vector<std::uint8_t> ros_cdr;
};

struct Publisher::Lane {
  Lane() { sem_init(&wake, 0, 0); }
  ~Lane() { sem_destroy(&wake); }
  Lane(const Lane&) = delete;
  Lane& operator=(const Lane&) = delete;
  std::vector<Topic*> topics;
  sem_t wake;
  /// Set by the lane's thread before it sleeps; the scheduler thread posts only then.
  std::atomic<bool> sleeping{false};
  std::atomic<std::uint64_t> wakeups{0};
  bool health = false;
  // The lane's thread only: the cadence of what it carries, learnt from the logical stamps.
  std::int64_t last_time_ns = 0;  ///< Of the newest message drained
  std::int64_t period_ns = 0;     ///< The shortest gap seen between two messages; 0: none yet
  std::thread thread;
};

Publisher::Publisher(const ResolvedGraph& graph, const Scheduler& scheduler)
    : graph_(graph),
      scheduler_(scheduler),
      wait_when_full_(graph.spec.scheduler.mode == SchedulerMode::kSimulated),
      spin_ns_(static_cast<std::int64_t>(graph.spec.dds.publisher_spin_s * 1e9)) {
  const DdsSpec& spec = graph.spec.dds;
  // Off the control loop's CPU: Cyclone's threads (made with the first participant) and ours.
  const AvoidCpu off_the_control_cpu(graph.spec.scheduler.mode == SchedulerMode::kRealtime
                                         ? graph.spec.scheduler.control_cpu
                                         : -1);
  participant_ = create_participant(
      spec.domain_id, spec.config,
      spec.robot_namespace.empty() ? "omniflow" : "omniflow/" + spec.robot_namespace);
  topics_of_channel_.resize(graph.channels.size());
  lanes_.push_back(std::make_unique<Lane>());
  lanes_.push_back(std::make_unique<Lane>());
  lanes_[0]->health = true;
  for (const ResolvedDdsTopic& resolved : graph.dds_topics) {
    auto topic = std::make_unique<Topic>(resolved.queue_bytes);
    const ResolvedChannel& channel = graph.channels[static_cast<std::size_t>(resolved.channel)];
    topic->name = resolved.topic;
    topic->channel_name = graph.channel_name(resolved.channel);
    topic->type = channel.type;
    topic->min_interval_ns = resolved.min_interval_ns;
    std::string dds_type;
    if (resolved.profile == DdsProfile::kRos2) {
      dds_type = dds_type_name_of_ros(resolved.ros_type);
      topic->convert = find_converter(channel.type->name, resolved.ros_type);
      if (topic->convert == nullptr) {
        throw DdsError(fmt::format("{}: no converter from {} to {}", resolved.topic,
                                   channel.type->name, resolved.ros_type));
      }
    } else {
      dds_type = channel.type->idl_type_name();
    }
    topic->writer = std::make_unique<TopicWriter>(
        participant_.get(), topic->name, dds_type,
        WriterQos{resolved.reliability == DdsReliability::kReliable,
                  resolved.durability == DdsDurability::kTransientLocal, resolved.depth});
    topic->descriptor = &topic->writer->descriptor();
    topic->decoded = channel.type->make_storage(1);
    topic->lane = is_bulk(channel.type->name) ? 1 : 0;
    lanes_[topic->lane]->topics.push_back(topic.get());
    topics_of_channel_[static_cast<std::size_t>(resolved.channel)].push_back(topic.get());
    topics_.push_back(std::move(topic));
  }
  if (spec.health_rate_hz > 0.0) {
    health_ = std::make_unique<Topic>(64);
    health_->name = (spec.robot_namespace.empty() ? "rt/" : "rt/" + spec.robot_namespace + "/") +
                    std::string("health");
    health_->channel_name = "(scheduler)";
    health_->type = find_message_type("omniflow.NodeHealth");
    // Reliable, and deep enough for one sample of every node: a monitor sees them all.
    health_->writer = std::make_unique<TopicWriter>(
        participant_.get(), health_->name, "omniflow::NodeHealth",
        WriterQos{true, false, std::max<int>(1, static_cast<int>(graph.nodes.size()))});
    health_->descriptor = &health_->writer->descriptor();
    health_interval_ns_ = static_cast<std::int64_t>(1e9 / spec.health_rate_hz);
    health_last_ticks_.assign(graph.nodes.size(), 0);
    topic_health_ = std::make_unique<Topic>(64);
    topic_health_->name = health_->name.substr(0, health_->name.size() - 6) + "dds_health";
    topic_health_->channel_name = "(scheduler)";
    topic_health_->type = find_message_type("omniflow.DdsTopicHealth");
    topic_health_->writer = std::make_unique<TopicWriter>(
        participant_.get(), topic_health_->name, "omniflow::DdsTopicHealth",
        WriterQos{true, false, static_cast<int>(topics_.size()) + 2});
    topic_health_->descriptor = &topic_health_->writer->descriptor();
  }
  for (auto& lane : lanes_) {
    Lane* raw = lane.get();
    lane->thread = std::thread([this, raw] { lane_loop(*raw); });
  }
}

Publisher::~Publisher() {
  finish();
}

void Publisher::on_publish(int channel, std::int64_t time_ns, const void* message) {
  const auto& topics = topics_of_channel_[static_cast<std::size_t>(channel)];
  if (topics.empty()) return;
  timespec wall{};
  clock_gettime(CLOCK_REALTIME, &wall);  // the vDSO: no system call
  const std::int64_t wall_ns =
      static_cast<std::int64_t>(wall.tv_sec) * 1'000'000'000 + wall.tv_nsec;
  for (Topic* topic : topics) {
    if (topic->min_interval_ns > 0) {
      // Decimation on a fixed grid of logical time, so which messages go out does not depend
      // on when they arrive within an interval.
      if (time_ns < topic->next_due_ns) continue;
      topic->next_due_ns = (time_ns / topic->min_interval_ns + 1) * topic->min_interval_ns;
    }
    const std::size_t size = topic->type->serialized_size(message);
    MessageRing::Header header;
    header.time_ns = time_ns;
    header.wall_ns = wall_ns;
    std::uint8_t* slot = topic->ring.reserve(size, header);
    // Simulated time is logical: waiting for the publisher costs wall time only, and every
    // message goes out. Realtime runs never wait (a message that fits no ring is dropped too).
    while (slot == nullptr && wait_when_full_ && topic->ring.fits(size)) {
      sem_post(&lanes_[topic->lane]->wake);
      std::this_thread::sleep_for(std::chrono::microseconds(100));
      slot = topic->ring.reserve(size, header);
    }
    if (slot == nullptr) {
      topic->dropped.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    topic->type->serialize(message, slot);
    topic->ring.commit();
    topic->queued.fetch_add(1, std::memory_order_relaxed);
    wake(*lanes_[topic->lane]);
  }
}

void Publisher::wake(Lane& lane) {
  // With the fence in lane_loop: either this load sees the thread's `sleeping`, or the thread's
  // emptiness check after setting it sees the commit. A message is never left unwoken.
  std::atomic_thread_fence(std::memory_order_seq_cst);
  if (lane.sleeping.load(std::memory_order_relaxed)) {
    lane.wakeups.fetch_add(1, std::memory_order_relaxed);
    sem_post(&lane.wake);
  }
}

void Publisher::fail(Topic& topic, const std::string& what) {
  topic.failed.fetch_add(1, std::memory_order_relaxed);
  const std::lock_guard lock(error_mutex_);
  if (first_error_.empty()) first_error_ = fmt::format("{}: {}", topic.name, what);
}

void Publisher::write(Topic& topic, std::int64_t wall_ns, std::span<const std::uint8_t> cdr) {
  try {
    if (topic.convert != nullptr) {
      void* message = topic.decoded->slot(0);
      topic.type->deserialize(cdr, message);
      topic.convert(message, RosFrames{}, topic.ros_cdr);
      topic.writer->write_cdr(topic.ros_cdr, wall_ns);
    } else {
      topic.writer->write_cdr(cdr, wall_ns);
    }
    topic.written.fetch_add(1, std::memory_order_relaxed);
    if (wall_ns > 0) {
      timespec now{};
      clock_gettime(CLOCK_REALTIME, &now);
      topic.handoff.record(static_cast<std::int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec -
                           wall_ns);
    }
  } catch (const std::exception& e) {
    fail(topic, e.what());
  }
}

bool Publisher::drain(Lane& lane) {
  std::size_t count = 0;
  for (Topic* topic : lane.topics) {
    count += topic->ring.drain(
        [&](const MessageRing::Header& header, std::span<const std::uint8_t> cdr) {
          const std::int64_t gap = header.time_ns - lane.last_time_ns;
          if (gap > 0) {
            lane.period_ns = lane.period_ns == 0 ? gap : std::min(lane.period_ns, gap);
            lane.last_time_ns = header.time_ns;
          }
          write(*topic, header.wall_ns, cdr);
        });
  }
  return count > 0;
}

bool Publisher::empty(const Lane& lane) const {
  return std::all_of(lane.topics.begin(), lane.topics.end(),
                     [](const Topic* topic) { return topic->ring.empty(); });
}

void Publisher::publish_health() {
  if (!scheduler_.nodes_ready()) return;  // configure() has not made the nodes yet
  const std::int64_t now = monotonic_ns();
  const double elapsed_s =
      health_last_ns_ > 0 ? static_cast<double>(now - health_last_ns_) * 1e-9 : 0.0;
  for (std::size_t n = 0; n < graph_.nodes.size(); ++n) {
    const NodeStatistics& stats = scheduler_.statistics(static_cast<int>(n));
    NodeHealth health;
    health.header.stamp_ns =
        static_cast<std::int64_t>(scheduler_.instants()) * graph_.base_period_ns;
    health.header.sequence_number = static_cast<std::uint32_t>(n);
    health.node_index = static_cast<std::uint32_t>(n);
    health.node_name = graph_.nodes[n].name;
    health.state = scheduler_.node_state(static_cast<int>(n));
    health.ticks = stats.ticks.load(std::memory_order_relaxed);
    health.rate_hz = elapsed_s > 0.0
                         ? static_cast<double>(health.ticks - health_last_ticks_[n]) / elapsed_s
                         : 0.0;
    health_last_ticks_[n] = health.ticks;
    health.deadline_misses = stats.deadline_misses.load(std::memory_order_relaxed);
    health.skipped_releases = stats.skipped_releases.load(std::memory_order_relaxed);
    health.execution_p50_ns = stats.execution.percentile_ns(0.5);
    health.execution_p99_ns = stats.execution.percentile_ns(0.99);
    health.execution_max_ns = stats.execution.max_ns();
    health_->queued.fetch_add(1, std::memory_order_relaxed);
    write(*health_, 0, cdr::serialize(health));
  }
  health_last_ns_ = now;
  std::uint32_t index = 0;
  auto send = [&](const Topic& topic) {
    DdsTopicHealth counters;
    counters.header.stamp_ns =
        static_cast<std::int64_t>(scheduler_.instants()) * graph_.base_period_ns;
    counters.header.sequence_number = index;
    counters.topic_index = index++;
    counters.topic = topic.name;
    counters.channel = topic.channel_name;
    counters.queued = topic.queued.load(std::memory_order_relaxed);
    counters.written = topic.written.load(std::memory_order_relaxed);
    counters.dropped = topic.dropped.load(std::memory_order_relaxed);
    counters.failed = topic.failed.load(std::memory_order_relaxed);
    counters.handoff_p50_ns = topic.handoff.percentile_ns(0.5);
    counters.handoff_p99_ns = topic.handoff.percentile_ns(0.99);
    topic_health_->queued.fetch_add(1, std::memory_order_relaxed);
    write(*topic_health_, 0, cdr::serialize(counters));
  };
  for (const auto& topic : topics_)
    send(*topic);
  send(*health_);
}

void Publisher::sleep_until(Lane& lane, std::int64_t deadline_monotonic_ns) {
  lane.sleeping.store(true, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_seq_cst);
  if (empty(lane) && !stopping_.load(std::memory_order_acquire)) {
    const timespec deadline{static_cast<time_t>(deadline_monotonic_ns / 1'000'000'000),
                            static_cast<long>(deadline_monotonic_ns % 1'000'000'000)};
    while (sem_clockwait(&lane.wake, CLOCK_MONOTONIC, &deadline) != 0 && errno == EINTR) {
    }
  }
  lane.sleeping.store(false, std::memory_order_relaxed);
  while (sem_trywait(&lane.wake) == 0) {  // one drain serves every post
  }
}

void Publisher::lane_loop(Lane& lane) {
  std::int64_t next_health = monotonic_ns();
  std::int64_t last_work = 0;
  while (!stopping_.load(std::memory_order_acquire)) {
    const bool worked = drain(lane);
    const std::int64_t now = monotonic_ns();
    if (lane.health && health_ && now >= next_health) {
      publish_health();
      next_health = std::max(next_health + health_interval_ns_, now);
    }
    if (worked) {
      last_work = now;
      // What dds_write woke (a reader on this machine, Cyclone's own threads) runs first, not
      // after this thread's bookkeeping: the sample is out, nothing here is more urgent.
      if (spin_ns_ > 0) sched_yield();
    }
    if (spin_ns_ > 0) {
      const std::int64_t origin = scheduler_.realtime_origin_ns();
      if (origin > 0 && lane.period_ns > spin_ns_) {
        // Realtime, and the window is shorter than the cadence: poll only around the tick
        // that should bring the next message (a quarter of the window before it, the rest
        // after). The timer that opens the window may be late by a wake-up; the window's
        // lead absorbs it. A window that closes empty falls back to sleeping until a post.
        const std::int64_t expected = origin + lane.last_time_ns + lane.period_ns;
        const std::int64_t open = expected - spin_ns_ / 4;
        const std::int64_t close = open + spin_ns_;
        if (now < open) {
          sleep_until(lane, open);
          continue;
        }
        if (now < close) {
          spin_pause();
          continue;
        }
      } else if (now - last_work < spin_ns_) {
        spin_pause();  // simulated, or a window as long as the cadence: poll throughout
        continue;
      }
    }
    // Woken by a commit or finish(); the health lane also when its next round is due.
    std::int64_t wake_at = now + 50'000'000;
    if (lane.health && health_) wake_at = std::min(wake_at, next_health);
    sleep_until(lane, wake_at);
  }
  drain(lane);
  if (lane.health && health_) publish_health();  // the final state of every node
}

void Publisher::finish() {
  if (finished_) return;
  finished_ = true;
  stopping_.store(true, std::memory_order_release);
  for (auto& lane : lanes_) {
    sem_post(&lane->wake);
    if (lane->thread.joinable()) lane->thread.join();
  }
}

std::vector<Publisher::TopicStatistics> Publisher::statistics() const {
  std::vector<TopicStatistics> out;
  auto add = [&](const Topic& topic) {
    out.push_back({topic.name, topic.descriptor->m_typename, topic.channel_name,
                   topic.queued.load(), topic.dropped.load(), topic.written.load(),
                   topic.failed.load(), topic.handoff.percentile_ns(0.5),
                   topic.handoff.percentile_ns(0.99)});
  };
  for (const auto& topic : topics_)
    add(*topic);
  if (health_) add(*health_);
  if (topic_health_) add(*topic_health_);
  return out;
}

std::string Publisher::first_error() const {
  const std::lock_guard lock(error_mutex_);
  return first_error_;
}

}  // namespace omniflow::dds
