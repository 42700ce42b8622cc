// The deterministic scheduler. Its semantics are specified in docs/scheduler.md; this header
// states the interface, the implementation follows the document step by step.
#pragma once

#include <sched.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "omniflow/graph.hpp"
#include "omniflow/histogram.hpp"
#include "omniflow/plugin.hpp"

namespace omniflow {

/// Sees every message at the instant it becomes visible, on the scheduler's thread, in the fixed
/// commit order. Must not block or allocate in a real-time run (the recorder copies into a
/// pre-allocated ring; the test hasher folds into a digest).
class MessageObserver {
 public:
  virtual ~MessageObserver() = default;
  virtual void on_publish(int channel, std::int64_t time_ns, const void* message) = 0;
};

/// Folds every published message into one digest per channel: what the determinism tests and
/// `omniflow run --digest` compare.
class StreamDigest final : public MessageObserver {
 public:
  explicit StreamDigest(const ResolvedGraph& graph);
  void on_publish(int channel, std::int64_t time_ns, const void* message) override;
  std::uint64_t channel_digest(int channel) const {
    return digests_[static_cast<std::size_t>(channel)];
  }
  std::uint64_t message_count(int channel) const {
    return counts_[static_cast<std::size_t>(channel)];
  }
  std::uint64_t combined() const;

 private:
  std::vector<const MessageTypeInfo*> types_;
  std::vector<std::uint64_t> digests_;
  std::vector<std::uint64_t> counts_;
};

class WakeUp;

enum class StopReason {
  kCompleted,      ///< The duration elapsed.
  kStopRequested,  ///< The stop flag was raised (Ctrl-C, SIGTERM, a test).
  kNodeFailure,    ///< A node failed and its policy is stop_graph.
  kDeadlineMiss,   ///< A node missed a deadline and its policy is stop.
  kFinished,       ///< A node returned Status::finished(): its work is done.
};
std::string_view to_string(StopReason reason);

/// Live and final figures for one node. Counters may be read while the graph runs.
struct NodeStatistics {
  std::atomic<std::uint64_t> ticks{0};
  std::atomic<std::uint64_t> deadline_misses{0};
  std::atomic<std::uint64_t> skipped_releases{0};
  DurationHistogram execution;
};

/// Runs one resolved graph: configure -> start -> run (or step) -> stop.
class Scheduler final {
 public:
  explicit Scheduler(ResolvedGraph graph);
  ~Scheduler();
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  /// Creates every node and calls configure() in execution order. Fails on the first node that
  /// refuses, naming it.
  Status configure();
  /// Starts worker threads and calls start() in execution order. A failure stops the nodes
  /// already started.
  Status start();
  /// Runs instants until the duration elapses, `stop_request` becomes true, or a policy stops the
  /// graph. In realtime mode this thread becomes the control loop (SCHED_FIFO when permitted).
  StopReason run(const std::atomic<bool>* stop_request = nullptr);
  /// Simulated mode: runs the next instant; false once the duration has elapsed or the graph was
  /// stopped by a policy.
  bool step();
  /// Waits for outstanding jobs and calls stop() of every started node in reverse order.
  Status stop();

  void set_observer(MessageObserver* observer) { observer_ = observer; }

  const ResolvedGraph& graph() const { return graph_; }
  std::int64_t now_ns() const;
  std::uint64_t instants() const { return instants_.load(std::memory_order_relaxed); }
  std::optional<StopReason> stop_reason() const { return stop_reason_; }
  const NodeStatistics& statistics(int node) const;
  NodeState node_state(int node) const;
  /// Whether statistics() and node_state() may be called, from any thread: true from the
  /// moment configure() has made every node's record (before the plugins configure).
  bool nodes_ready() const { return nodes_ready_.load(std::memory_order_acquire); }
  /// Why a node failed, or "".
  const std::string& node_failure(int node) const;
  /// After StopReason::kFinished: which node ended the run and the reason it gave.
  const std::string& finished_by() const { return finished_by_; }
  /// Realtime mode: how late the control loop woke up after each absolute sleep.
  const DurationHistogram& wakeup_latency() const { return wakeup_latency_; }
  /// Realtime mode: how long each instant took on the control loop, from wake-up to sleep
  /// (synchronous nodes' ticks, commits, releases and hand-offs to workers).
  const DurationHistogram& instant_duration() const { return instant_duration_; }
  /// Realtime mode, after run() began: the CLOCK_MONOTONIC time in ns of logical time 0, so
  /// that a release's wall time is this + its logical time (latency measurements use it).
  /// Any thread: 0 until then (and in simulated mode).
  std::int64_t realtime_origin_ns() const {
    return realtime_origin_ns_.load(std::memory_order_acquire);
  }
  /// Realtime mode: instants that started after their time had already passed (catch-up).
  std::uint64_t late_instants() const { return late_instants_.load(std::memory_order_relaxed); }
  /// Set-up problems worth saying loudly (no SCHED_FIFO, no mlockall).
  const std::vector<std::string>& warnings() const { return warnings_; }
  std::uint64_t total_deadline_misses() const;

 private:
  struct NodeRuntime;
  struct ChannelRuntime;
  class Worker;
  class Context;

  void run_instant(std::int64_t tick, std::int64_t instant_deadline_ns);
  void release(NodeRuntime& node, std::int64_t tick, std::int64_t instant_deadline_ns);
  void execute(NodeRuntime& node);
  void finish_job(NodeRuntime& node, std::int64_t tick, bool late);
  void commit(ChannelRuntime& channel, int slot, std::int64_t tick);
  void reannounce(ChannelRuntime& channel, std::int64_t tick);
  void fail_node(NodeRuntime& node, std::string reason);
  void wait_for_job(NodeRuntime& node);
  void request_stop(StopReason reason);
  void enter_realtime();

  ResolvedGraph graph_;
  std::vector<std::unique_ptr<NodeRuntime>> nodes_;
  std::vector<std::unique_ptr<ChannelRuntime>> channels_;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::unique_ptr<WakeUp> job_done_;  ///< Workers wake the scheduler thread waiting for a job.
  MessageObserver* observer_ = nullptr;
  std::int64_t next_tick_ = 0;
  /// CLOCK_MONOTONIC time of tick 0 (realtime); atomic, as the DDS publisher reads it.
  std::atomic<std::int64_t> realtime_origin_ns_{0};
  std::atomic<std::uint64_t> instants_{0};
  std::optional<StopReason> stop_reason_;
  bool configured_ = false;
  std::atomic<bool> nodes_ready_{false};
  bool started_ = false;
  bool realtime_ = false;
  DurationHistogram wakeup_latency_;
  DurationHistogram instant_duration_;
  std::atomic<std::uint64_t> late_instants_{0};
  int cpu_latency_fd_ = -1;
  bool pinned_ = false;
  cpu_set_t worker_cpus_{};  ///< Held open while running realtime: PM QoS request for 0 us.
  std::vector<std::string> warnings_;
  std::string finished_by_;
};

}  // namespace omniflow
