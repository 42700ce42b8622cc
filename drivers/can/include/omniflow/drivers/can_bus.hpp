// CAN frames and the bus they travel on: SocketCAN on Linux, or an in-process virtual bus that
// simulated graphs use by default (deterministic, and no kernel support needed).
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace omniflow::drivers {

/// One classic CAN frame (at most 8 data bytes). `id` is 11 bits, or 29 with `extended`.
struct CanFrame final {
  std::uint32_t id = 0;
  bool extended = false;
  std::uint8_t length = 0;  ///< DLC: how many of `data` are used, 0-8
  std::array<std::uint8_t, 8> data{};
  std::int64_t timestamp_ns = 0;  ///< reception time (the kernel's, on SocketCAN)

  friend bool operator==(const CanFrame&, const CanFrame&) = default;
};

/// Where a protocol's encoder puts the frames of one cycle. Implementations do not allocate.
class CanFrameSink {
 public:
  virtual ~CanFrameSink() = default;
  virtual void send(const CanFrame& frame) = 0;
};

/// A receive filter as SocketCAN applies it: a frame passes when (frame.id & mask) == (id &
/// mask). No filters: everything passes.
struct CanFilter final {
  std::uint32_t id = 0;
  std::uint32_t mask = 0;
};

/// What the controller reported in an error frame (SocketCAN's CAN_ERR_* classes).
struct CanBusErrors final {
  bool bus_off = false;
  bool error_passive = false;
  bool error_warning = false;
  bool controller_restarted = false;
  bool lost_arbitration = false;
  bool no_acknowledgement = false;
  bool protocol_violation = false;

  /// What either report says.
  CanBusErrors& operator|=(const CanBusErrors& other) {
    bus_off |= other.bus_off;
    error_passive |= other.error_passive;
    error_warning |= other.error_warning;
    controller_restarted |= other.controller_restarted;
    lost_arbitration |= other.lost_arbitration;
    no_acknowledgement |= other.no_acknowledgement;
    protocol_violation |= other.protocol_violation;
    return *this;
  }
};

/// Outcome of an operation on a bus: ok, or why not, in words that name the interface.
struct CanResult final {
  bool ok = true;
  std::string error;
  static CanResult success() { return {}; }
  static CanResult failure(std::string message) { return {false, std::move(message)}; }
};

/// A CAN bus endpoint. Not thread-safe: one owner (the drive node's tick) sends and receives.
class CanBus {
 public:
  virtual ~CanBus() = default;
  /// Queues one frame for transmission without blocking; a full queue is an error, not a wait.
  virtual CanResult send(const CanFrame& frame) = 0;
  /// The next received frame that passes the filters, waiting at most `timeout_ns` (0: only
  /// what has already arrived). Error frames are not returned: they update errors().
  virtual std::optional<CanFrame> receive(std::int64_t timeout_ns) = 0;
  virtual CanResult set_filters(const std::vector<CanFilter>& filters) = 0;
  /// Error state seen since the last call (cleared by reading).
  virtual CanBusErrors take_errors() = 0;
  virtual std::string name() const = 0;
};

class VirtualCanNetwork;

/// An in-process bus: every endpoint of one VirtualCanNetwork receives what the others send
/// (not its own frames, as SocketCAN's default), in send order, stamped with the network's
/// logical clock. Deterministic: no threads, no time of its own.
class VirtualCanBus final : public CanBus {
 public:
  CanResult send(const CanFrame& frame) override;
  std::optional<CanFrame> receive(std::int64_t timeout_ns) override;
  CanResult set_filters(const std::vector<CanFilter>& filters) override;
  CanBusErrors take_errors() override;
  std::string name() const override { return name_; }

  /// Makes the bus refuse frames and report bus-off until restore() (fault injection).
  void inject_bus_off();
  void restore();

 private:
  friend class VirtualCanNetwork;
  VirtualCanBus(VirtualCanNetwork& network, std::string name, std::size_t queue_limit);
  bool passes(const CanFrame& frame) const;

  VirtualCanNetwork* network_;
  std::string name_;
  std::size_t queue_limit_;
  std::deque<CanFrame> received_;
  std::vector<CanFilter> filters_;
  CanBusErrors errors_;
  bool bus_off_ = false;
  std::uint64_t dropped_ = 0;
};

/// The wire of the virtual bus. Endpoints live as long as the network.
class VirtualCanNetwork final {
 public:
  /// `queue_limit` frames per endpoint: beyond it a frame is dropped (as a full socket buffer
  /// drops), and counted.
  VirtualCanBus& add_endpoint(const std::string& name, std::size_t queue_limit = 1024);
  void set_time_ns(std::int64_t now_ns) { now_ns_ = now_ns; }
  std::int64_t time_ns() const { return now_ns_; }
  /// Frames dropped because an endpoint's queue was full, over all endpoints.
  std::uint64_t dropped() const;

 private:
  friend class VirtualCanBus;
  void deliver(const VirtualCanBus& from, const CanFrame& frame);
  std::vector<std::unique_ptr<VirtualCanBus>> endpoints_;
  std::int64_t now_ns_ = 0;
};

/// A raw SocketCAN socket (AF_CAN, CAN_RAW) bound to one interface, closed on destruction.
/// Non-blocking; receive() waits with poll(); frames carry the kernel's receive timestamp.
class SocketCanBus final : public CanBus {
 public:
  /// Opens and binds. On failure returns null and says why in `error`: no CAN in this kernel,
  /// no such interface, the interface is down, or no permission.
  static std::unique_ptr<SocketCanBus> open(const std::string& interface, std::string& error);
  ~SocketCanBus() override;
  SocketCanBus(const SocketCanBus&) = delete;
  SocketCanBus& operator=(const SocketCanBus&) = delete;

  CanResult send(const CanFrame& frame) override;
  std::optional<CanFrame> receive(std::int64_t timeout_ns) override;
  CanResult set_filters(const std::vector<CanFilter>& filters) override;
  CanBusErrors take_errors() override;
  std::string name() const override { return interface_; }
  /// Room for this many bytes of received frames in the kernel (about 1 KiB a frame), for a
  /// reader that may be descheduled for a while: SO_RCVBUFFORCE as root, else SO_RCVBUF.
  CanResult set_receive_buffer_bytes(int bytes);

 private:
  SocketCanBus(int fd, std::string interface) : fd_(fd), interface_(std::move(interface)) {}
  int fd_;
  std::string interface_;
  CanBusErrors errors_;
};

/// Decodes a SocketCAN error frame's class bits and data bytes (linux/can/error.h).
CanBusErrors decode_error_frame(std::uint32_t can_id, const std::array<std::uint8_t, 8>& data);
/// The error frame's class bits (returned in `id`, without CAN_ERR_FLAG) and data bytes that
/// SocketCAN would report for `errors`: what a simulated controller injects.
CanFrame encode_error_frame(const CanBusErrors& errors);

}  // namespace omniflow::drivers
