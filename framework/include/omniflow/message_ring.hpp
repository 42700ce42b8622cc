// The hand-off from the scheduler thread to a background thread, for the message observers
// that must never hold up a tick (the recorder, the DDS publisher).
#pragma once

#include <atomic>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

namespace omniflow {

/// Single-producer, single-consumer ring of variable-size messages, each with a fixed header.
/// The producer (the scheduler thread) reserves, fills and commits; the consumer drains. Both
/// sides are wait-free: no allocation after construction, no lock, no system call.
///
/// Layout: a header, then the payload padded to 8 bytes. Positions count bytes ever written
/// (unwrapped), so head - tail is the fill. A message never straddles the end: the producer
/// publishes a wrap marker on its own first, which is what makes every message that fits()
/// eventually fit once the consumer catches up (a producer that waits for room cannot hang).
class MessageRing final {
 public:
  /// What travels with each message. `size` is set by reserve().
  struct Header {
    std::uint32_t size = 0;
    std::uint32_t tag = 0;       ///< The producer's own: a channel or topic index.
    std::uint32_t sequence = 0;  ///< The producer's own.
    std::uint32_t reserved = 0;
    std::int64_t time_ns = 0;  ///< Logical time.
    std::int64_t wall_ns = 0;  ///< CLOCK_REALTIME when queued.
  };

  /// `bytes` is rounded up to a multiple of 8, and to at least 64.
  explicit MessageRing(std::size_t bytes);
  MessageRing(const MessageRing&) = delete;
  MessageRing& operator=(const MessageRing&) = delete;

  /// Whether a message of `payload` bytes can ever fit (in the empty ring).
  bool fits(std::size_t payload) const {
    return 2 * sizeof(Header) + padded(payload) <= buffer_.size();
  }
  /// Producer: room for `payload` bytes after `header`, or nullptr when there is none now.
  /// Nothing is visible to the consumer before commit().
  std::uint8_t* reserve(std::size_t payload, const Header& header);
  /// Producer: makes the message reserve() returned visible.
  void commit() { head_.store(pending_head_, std::memory_order_release); }
  /// Either side: whether the consumer has anything to take.
  bool empty() const {
    return tail_.load(std::memory_order_acquire) == head_.load(std::memory_order_acquire);
  }
  /// Consumer: calls f(header, payload) for each message, oldest first, and frees it after f
  /// returns. Returns how many.
  template <class F>
  std::size_t drain(F&& f);
  std::size_t capacity() const { return buffer_.size(); }

 private:
  static constexpr std::uint32_t kWrap = 0xFFFFFFFFU;
  static std::size_t padded(std::size_t n) { return (n + 7) / 8 * 8; }
  std::size_t free_bytes(std::size_t head) const {
    return buffer_.size() - (head - tail_.load(std::memory_order_acquire));
  }

  std::vector<std::uint8_t> buffer_;
  std::atomic<std::size_t> head_{0};
  std::atomic<std::size_t> tail_{0};
  std::size_t pending_head_ = 0;  ///< Producer only.
};

template <class F>
std::size_t MessageRing::drain(F&& f) {
  const std::size_t capacity = buffer_.size();
  std::size_t tail = tail_.load(std::memory_order_relaxed);
  const std::size_t head = head_.load(std::memory_order_acquire);
  std::size_t count = 0;
  while (tail < head) {
    const std::size_t position = tail % capacity;
    if (capacity - position < sizeof(Header)) {  // too little room for a marker: implicit wrap
      tail += capacity - position;
      continue;
    }
    Header header;
    std::memcpy(&header, buffer_.data() + position, sizeof header);
    if (header.size == kWrap) {
      tail += capacity - position;
      continue;
    }
    f(static_cast<const Header&>(header),
      std::span<const std::uint8_t>(buffer_.data() + position + sizeof(Header), header.size));
    ++count;
    tail += sizeof(Header) + padded(header.size);
    tail_.store(tail, std::memory_order_release);
  }
  tail_.store(tail, std::memory_order_release);
  return count;
}

}  // namespace omniflow
