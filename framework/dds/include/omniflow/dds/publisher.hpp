// Publishes a running graph's channels on DDS, as the graph file's `dds:` section says
// (docs/dds.md), without ever holding up a tick.
//
// On the scheduler's thread, at each commit, on_publish() does only this: a decimation test in
// logical time, the message's CDR into that topic's pre-allocated ring (no allocation, no lock),
// and, only when the publisher thread sleeps, a semaphore post to wake it (a futex wake, which
// never blocks). A full ring drops the message and counts it. Two publisher threads take it
// from there: conversion to the ROS 2 type, Cyclone's sample, dds_write. Bulk topics (grids,
// images, paths) have their own thread, so a megabyte map never delays the state stream.
//
// With `dds.publisher_spin_s` > 0 a publisher thread polls instead of sleeping: in realtime
// mode in a window around each tick that should bring a message (its cadence is learnt from
// the logical stamps), otherwise after every message. That saves the tick's post and the
// thread's wake-up, which on a VM is most of the time from the tick to the wire.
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
#include "omniflow/message_ring.hpp"
#include "omniflow/scheduler.hpp"

namespace omniflow::dds {

/// True when the publisher can write `omniflow_type` as `ros_type` (every row of kRosTwins).
bool has_ros_converter(std::string_view omniflow_type, std::string_view ros_type);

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
  bool empty(const Lane& lane) const;
  /// Sleeps on the lane's semaphore until a post or `deadline_monotonic_ns`, unless there is
  /// work already.
  void sleep_until(Lane& lane, std::int64_t deadline_monotonic_ns);
  /// `wall_ns`: the DDS source timestamp, the wall time the tick published it.
  void write(Topic& topic, std::int64_t wall_ns, std::span<const std::uint8_t> cdr);
  void publish_health();
  /// Scheduler thread, after a commit: wakes the lane's thread if it sleeps.
  void wake(Lane& lane);
  void fail(Topic& topic, const std::string& what);

  const ResolvedGraph& graph_;
  const Scheduler& scheduler_;
  Entity participant_;
  std::vector<std::unique_ptr<Topic>> topics_;
  std::vector<std::vector<Topic*>> topics_of_channel_;
  std::unique_ptr<Topic> health_;        ///< NodeHealth, rt/<ns>/health
  std::unique_ptr<Topic> topic_health_;  ///< DdsTopicHealth, rt/<ns>/dds_health
  std::int64_t health_interval_ns_ = 0;
  std::vector<std::uint64_t> health_last_ticks_;
  std::int64_t health_last_ns_ = 0;
  std::vector<std::unique_ptr<Lane>> lanes_;
  bool wait_when_full_ = false;
  std::int64_t spin_ns_ = 0;
  std::atomic<bool> stopping_{false};
  mutable std::mutex error_mutex_;  ///< Publisher threads only, never the scheduler's.
  std::string first_error_;
  bool finished_ = false;
};

}  // namespace omniflow::dds
