// Publishes a running graph's channels on DDS, as the graph file's `dds:` section says
// (docs/dds.md), without ever holding up a tick.
//
// On the scheduler's thread, at each commit, on_publish() does only this: a decimation test in
// logical time, the message's CDR into that topic's pre-allocated ring (no allocation, no lock),
// and a semaphore post that wakes the publisher thread (a futex wake, which never blocks). A
// full ring drops the message and counts it. Two publisher threads take it from there:
// conversion to the ROS 2 type, Cyclone's sample, dds_write. Bulk topics (grids, images, paths)
// have their own thread, so a megabyte map never delays the state stream.
#pragma once

#include <semaphore.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "omniflow/dds/dds.hpp"
#include "omniflow/dds/ros2_conversions.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/histogram.hpp"
#include "omniflow/scheduler.hpp"

namespace omniflow::dds {

/// True when the publisher can write `omniflow_type` as `ros_type` (every row of kRosTwins).
bool has_ros_converter(std::string_view omniflow_type, std::string_view ros_type);

/// Single producer, single consumer ring of variable-size messages: the scheduler thread
/// writes, one publisher thread reads. Wait-free on both sides.
class MessageRing final {
 public:
  explicit MessageRing(std::size_t bytes);
  /// Reserves room for `payload` bytes stamped `time_ns` (logical) and `wall_ns`
  /// (CLOCK_REALTIME when it was queued); nullptr when full. commit() publishes.
  std::uint8_t* reserve(std::size_t payload, std::int64_t time_ns, std::int64_t wall_ns = 0);
  void commit();
  /// Whether a message of `payload` bytes can ever fit (an empty ring holds it).
  bool fits(std::size_t payload) const;
  /// Calls f(time_ns, wall_ns, span) for each message, oldest first, and frees it.
  template <class F>
  std::size_t drain(F&& f);
  std::size_t capacity() const { return buffer_.size(); }

 private:
  struct Entry {
    std::uint32_t size;  ///< kWrap: continue at the start.
    std::uint32_t reserved;
    std::int64_t time_ns;
    std::int64_t wall_ns;
  };
  static constexpr std::uint32_t kWrap = 0xFFFFFFFFU;
  static std::size_t padded(std::size_t n) { return (n + 7) / 8 * 8; }
  std::vector<std::uint8_t> buffer_;
  std::atomic<std::size_t> head_{0};
  std::atomic<std::size_t> tail_{0};
  std::size_t pending_head_ = 0;
};

class Publisher final : public MessageObserver {
 public:
  struct TopicStatistics {
    std::string topic;
    std::string type;           ///< DDS type name
    std::string channel;        ///< node.port, or "(scheduler)" for health
    std::uint64_t queued = 0;   ///< handed to the ring
    std::uint64_t dropped = 0;  ///< the ring was full (the publisher thread fell behind)
    std::uint64_t written = 0;  ///< dds_write succeeded
    std::uint64_t failed = 0;   ///< conversion or dds_write failed
    /// From the tick's publish (on the scheduler thread) to dds_write's return, ns: the
    /// hand-off to the publisher thread, the conversion and Cyclone's serialisation.
    std::int64_t handoff_p50_ns = 0;
    std::int64_t handoff_p99_ns = 0;
  };

  /// Creates the participant, topics and writers (throws DdsError). `scheduler` supplies node
  /// health; it must outlive the publisher.
  Publisher(const ResolvedGraph& graph, const Scheduler& scheduler);
  ~Publisher() override;
  Publisher(const Publisher&) = delete;
  Publisher& operator=(const Publisher&) = delete;

  void on_publish(int channel, std::int64_t time_ns, const void* message) override;
  /// Writes what is queued, stops the threads. Idempotent.
  void finish();

  std::vector<TopicStatistics> statistics() const;
  /// Empty, or the first failure to convert or write (with its topic).
  std::string first_error() const;
  dds_entity_t participant() const { return participant_.get(); }

 private:
  struct Topic;
  struct Lane;
  void lane_loop(Lane& lane);
  bool drain(Lane& lane);
  /// `wall_ns`: the DDS source timestamp, the wall time the tick published it.
  void write(Topic& topic, std::int64_t wall_ns, std::span<const std::uint8_t> cdr);
  void publish_health();
  void fail(Topic& topic, const std::string& what);

  const ResolvedGraph& graph_;
  const Scheduler& scheduler_;
  Entity participant_;
  std::vector<std::unique_ptr<Topic>> topics_;
  std::vector<std::vector<Topic*>> topics_of_channel_;
  std::unique_ptr<Topic> health_;
  std::int64_t health_interval_ns_ = 0;
  std::vector<std::uint64_t> health_last_ticks_;
  std::int64_t health_last_ns_ = 0;
  std::vector<std::unique_ptr<Lane>> lanes_;
  bool wait_when_full_ = false;
  std::atomic<bool> stopping_{false};
  mutable std::mutex error_mutex_;  ///< Publisher threads only, never the scheduler's.
  std::string first_error_;
  bool finished_ = false;
};

template <class F>
std::size_t MessageRing::drain(F&& f) {
  const std::size_t capacity = buffer_.size();
  std::size_t tail = tail_.load(std::memory_order_relaxed);
  const std::size_t head = head_.load(std::memory_order_acquire);
  std::size_t count = 0;
  while (tail < head) {
    const std::size_t position = tail % capacity;
    if (capacity - position < sizeof(Entry)) {
      tail += capacity - position;
      continue;
    }
    Entry entry;
    std::memcpy(&entry, buffer_.data() + position, sizeof entry);
    if (entry.size == kWrap) {
      tail += capacity - position;
      continue;
    }
    f(entry.time_ns, entry.wall_ns,
      std::span<const std::uint8_t>(buffer_.data() + position + sizeof(Entry), entry.size));
    ++count;
    tail += sizeof(Entry) + padded(entry.size);
    tail_.store(tail, std::memory_order_release);
  }
  tail_.store(tail, std::memory_order_release);
  return count;
}

}  // namespace omniflow::dds
