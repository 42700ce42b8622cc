// A node's end of a CAN bus: the graph's virtual bus, which is a port connection of type
// CanFrames (frames per tick, error frames flagged, so the bus is recorded and replayed like
// every other stream), or a SocketCAN interface. Nodes that speak a drive protocol use one
// endpoint, whatever the bus.
#pragma once

#include <algorithm>
#include <memory>
#include <string>
#include <utility>

#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/messages.hpp"
#include "omniflow/plugin.hpp"

namespace omniflow::drivers {

inline CanFrameRecord to_record(const CanFrame& frame, bool error_frame = false) {
  CanFrameRecord record;
  record.timestamp_ns = frame.timestamp_ns;
  record.id = frame.id;
  record.flags = static_cast<std::uint8_t>((frame.extended ? CanFrameRecord::kExtended : 0U) |
                                           (error_frame ? CanFrameRecord::kError : 0U));
  record.length = std::min<std::uint8_t>(frame.length, 8);
  record.data = frame.data;
  return record;
}

inline CanFrame from_record(const CanFrameRecord& record) {
  CanFrame frame;
  frame.timestamp_ns = record.timestamp_ns;
  frame.id = record.id;
  frame.extended = (record.flags & CanFrameRecord::kExtended) != 0;
  frame.length = std::min<std::uint8_t>(record.length, 8);
  frame.data = record.data;
  return frame;
}

inline bool is_error_record(const CanFrameRecord& record) {
  return (record.flags & CanFrameRecord::kError) != 0;
}

/// One node's end of a bus. `bus` is "virtual" (the node's rx / tx ports) or a SocketCAN
/// interface name. Each tick: receive(), begin_tick(), then send() the tick's frames. The tx
/// port shows what was sent on either bus.
class CanEndpoint final : public CanFrameSink {
 public:
  /// At most this many frames are taken in, or sent, in one tick: a babbling node cannot hold
  /// the control loop, and the tx message is sized once.
  static constexpr std::size_t kMaxFramesPerTick = 64;

  explicit CanEndpoint(std::string bus = "virtual") : bus_(std::move(bus)) {}
  bool is_virtual() const { return bus_ == "virtual"; }
  const std::string& name() const { return bus_; }

  /// For start(): opens the socket, or says why not in words that name the interface.
  CanResult open() {
    if (is_virtual()) return CanResult::success();
    std::string error;
    socket_ = SocketCanBus::open(bus_, error);
    return socket_ ? CanResult::success() : CanResult::failure(error);
  }
  void close() { socket_.reset(); }

  /// Calls on_frame(frame) for each data frame that arrived (the rx port's message when it is
  /// fresh, or what the socket holds) and returns the error frames' reports.
  template <class OnFrame>
  CanBusErrors receive(const Input<CanFrames>& rx, OnFrame&& on_frame) {
    CanBusErrors errors;
    if (socket_) {
      for (std::size_t i = 0; i < kMaxFramesPerTick; ++i) {
        const auto frame = socket_->receive(0);
        if (!frame) break;
        ++received_;
        on_frame(*frame);
      }
      return socket_->take_errors();
    }
    if (!rx.fresh() || rx.get() == nullptr) return errors;
    // The virtual bus carries one message per tick of the sender; a gap is frames not heard.
    if (last_rx_sequence_ != 0 && rx.sequence() > last_rx_sequence_ + 1)
      missed_ticks_ += rx.sequence() - last_rx_sequence_ - 1;
    last_rx_sequence_ = rx.sequence();
    for (const CanFrameRecord& record : rx.get()->frames) {
      if (is_error_record(record)) {
        errors |= decode_error_frame(record.id, record.data);
        continue;
      }
      ++received_;
      on_frame(from_record(record));
    }
    return errors;
  }
  /// Hearing nothing on purpose this tick (a node that is off the bus): nothing is missed.
  void skip(const Input<CanFrames>& rx) { last_rx_sequence_ = rx.sequence(); }

  /// Starts this tick's tx message, sized once per slot so that no tick allocates later.
  void begin_tick(CanFrames& tx, std::int64_t now_ns, std::uint32_t sequence) {
    tx.header = {now_ns, sequence, Frame::kRobot};
    tx.frames.clear();
    if (tx.frames.capacity() < kMaxFramesPerTick + 2) tx.frames.reserve(kMaxFramesPerTick + 2);
    tx_ = &tx;
    now_ns_ = now_ns;
    tick_failed_ = false;
  }
  /// Stamps and sends one frame; a refusal by the bus is counted and remembered for the tick.
  void send(const CanFrame& frame) override {
    CanFrame stamped = frame;
    stamped.timestamp_ns = now_ns_;
    if (socket_ && !socket_->send(stamped).ok) {
      ++send_failures_;
      tick_failed_ = true;
      return;
    }
    ++sent_;
    if (tx_ != nullptr && tx_->frames.size() < kMaxFramesPerTick)
      tx_->frames.push_back(to_record(stamped));
  }
  /// An error frame on the virtual bus, as a simulated controller reports one.
  void send_error(const CanBusErrors& errors) {
    CanFrame frame = encode_error_frame(errors);
    frame.timestamp_ns = now_ns_;
    if (tx_ != nullptr) tx_->frames.push_back(to_record(frame, true));
  }
  /// After the last tick: no tx message any more (stop() may still send on the socket).
  void end_ticks() { tx_ = nullptr; }

  bool tick_failed() const { return tick_failed_; }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t received() const { return received_; }
  std::uint64_t send_failures() const { return send_failures_; }
  std::uint64_t missed_ticks() const { return missed_ticks_; }

 private:
  std::string bus_;
  std::unique_ptr<SocketCanBus> socket_;
  CanFrames* tx_ = nullptr;
  std::int64_t now_ns_ = 0;
  bool tick_failed_ = false;
  std::uint64_t sent_ = 0;
  std::uint64_t received_ = 0;
  std::uint64_t send_failures_ = 0;
  std::uint64_t missed_ticks_ = 0;
  std::uint64_t last_rx_sequence_ = 0;
};

}  // namespace omniflow::drivers
