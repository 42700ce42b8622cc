// Deterministic replay of a recording: the graph's source nodes (hardware, or the simulator
// standing in for it) are replaced by their recorded streams, every other node is recomputed
// in simulated time, and, with verification, each recomputed message is compared bit for bit
// with the recorded one.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "omniflow/graph.hpp"
#include "omniflow/mcap.hpp"
#include "omniflow/scheduler.hpp"

namespace omniflow {

/// Where a recomputed stream first differs from its recording.
struct Divergence {
  std::string channel;       ///< "node.port"
  std::int64_t time_ns = 0;  ///< Logical time of the message (recorded or replayed).
  std::uint64_t index = 0;   ///< 0-based message number on the channel.
  std::string what;          ///< "field x_m: recorded 0.1 replayed 0.10000000000000002 ..."
};

struct ChannelVerdict {
  std::string channel;
  std::uint64_t recorded = 0;  ///< Messages in the log (within the replayed span).
  std::uint64_t replayed = 0;
  std::uint64_t differing = 0;  ///< Compared messages that differ (time or content).
  std::optional<Divergence> first;
  bool verified = false;  ///< False for source channels and channels the log lacks.
  std::string note;
};

struct ReplayResult {
  StopReason reason = StopReason::kCompleted;
  std::vector<ChannelVerdict> channels;  ///< In graph channel order.
  std::vector<std::string> sources;      ///< Nodes fed from the log.
  /// "node 'x' failed: cause", for each node that failed: a player whose recorded message does
  /// not decode, or a recomputed node. A replay with failures did not replay the log.
  std::vector<std::string> failures;
  std::int64_t logical_ns = 0;
  double wall_s = 0.0;
  bool identical() const;
  /// The earliest divergence over all channels, if any.
  std::optional<Divergence> first_divergence() const;
};

/// Prepares a resolved graph for replay of `log`: its source nodes (marked `source: true`, or
/// with no connected inputs) become players of their recorded outputs. Throws
/// std::runtime_error when the log lacks a source's stream or holds another schema.
/// One replay per process at a time: the players find their streams through a process-wide
/// hand-over, because the scheduler creates nodes through argument-free descriptors.
class Replay final {
 public:
  Replay(ResolvedGraph graph, std::shared_ptr<const mcap::Contents> log, bool verify);
  ~Replay();
  Replay(const Replay&) = delete;
  Replay& operator=(const Replay&) = delete;

  /// Configures, runs to the end of the log (or of the graph's duration), stops, and compares.
  ReplayResult run(const std::atomic<bool>* stop_request = nullptr);
  Scheduler& scheduler() { return *scheduler_; }

 private:
  class Verifier;
  std::shared_ptr<const mcap::Contents> log_;
  std::unique_ptr<Scheduler> scheduler_;
  std::unique_ptr<Verifier> verifier_;
  std::vector<std::string> sources_;
};

}  // namespace omniflow
