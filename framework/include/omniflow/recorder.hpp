// The recorder: writes chosen channels of a running graph to an MCAP file, off the real-time
// path. The scheduler thread only serialises each message into a pre-allocated ring (no
// allocation, no lock, no system call); a writer thread drains the ring into chunks. A full
// ring drops the message and counts it, and a failed write is reported: nothing is lost
// silently.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "omniflow/graph.hpp"
#include "omniflow/mcap.hpp"
#include "omniflow/message_ring.hpp"
#include "omniflow/scheduler.hpp"

namespace omniflow {

class Recorder final : public MessageObserver {
 public:
  struct Options {
    std::filesystem::path file;
    /// Channel names ("node.port") to record; empty records every channel.
    std::vector<std::string> channels;
    std::size_t ring_bytes = std::size_t{64} << 20;
    std::size_t chunk_bytes = std::size_t{1} << 20;
    mcap::Writer::Compression compression = mcap::Writer::Compression::kZstd;
    /// false: no writer thread; the ring is drained only by finish(). For tests that measure
    /// the scheduler thread's side alone.
    bool background_writer = true;
    /// Simulated runs wait for room in the ring instead of dropping: time is logical there, so
    /// waiting costs nothing but wall time. Realtime runs must not wait, and drop and count.
    bool wait_when_full = false;
    /// Written as the MCAP metadata record "omniflow.run" (graph file, overrides), so that
    /// `omniflow replay` can rebuild the graph without being told.
    std::map<std::string, std::string> run_metadata;
  };

  /// Opens the file and writes its schemas and channels. Throws std::invalid_argument for an
  /// unknown channel name (listing the graph's channels) and std::runtime_error for I/O.
  Recorder(const ResolvedGraph& graph, Options options);
  ~Recorder() override;
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  /// Scheduler thread, at each commit: serialise into the ring, or count a drop.
  void on_publish(int channel, std::int64_t time_ns, const void* message) override;
  /// Drains the ring, closes the file. Call after the run; idempotent.
  void finish();

  /// Messages put in the ring; after finish(), written() says how many reached the file.
  std::uint64_t recorded() const { return recorded_.load(); }
  std::uint64_t written() const { return writer_->messages_written(); }
  /// Messages dropped, whether for a full ring or, among them, for being larger than it.
  std::uint64_t dropped() const { return dropped_.load(); }
  std::uint64_t oversize() const { return oversize_; }
  /// The first message larger than the ring: its channel name and its size in bytes.
  const std::string& oversize_channel() const { return oversize_channel_; }
  std::size_t oversize_bytes() const { return oversize_bytes_; }
  std::size_t ring_bytes() const { return ring_.capacity(); }
  /// Empty, or why the file is incomplete (a write failed).
  std::string error() const;
  std::uint64_t bytes_written() const;

 private:
  void drain();
  void writer_loop();

  const ResolvedGraph& graph_;
  std::vector<int> mcap_channel_;  ///< Per graph channel: MCAP channel id, or -1 if not recorded.
  std::unique_ptr<mcap::Writer> writer_;
  MessageRing ring_;
  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> recorded_{0};
  std::atomic<std::uint64_t> dropped_{0};
  std::int64_t first_drop_ns_ = -1;
  std::uint64_t oversize_ = 0;  ///< Scheduler thread only.
  std::string oversize_channel_;
  std::size_t oversize_bytes_ = 0;
  bool wait_when_full_ = false;
  std::vector<std::uint32_t> sequence_;
  std::thread thread_;
  bool finished_ = false;
};

}  // namespace omniflow
