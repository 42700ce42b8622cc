#include "omniflow/message_ring.hpp"

#include <algorithm>

namespace omniflow {

MessageRing::MessageRing(std::size_t bytes)
    : buffer_(padded(std::max<std::size_t>(bytes, 64)), 0) {}

std::uint8_t* MessageRing::reserve(std::size_t payload, const Header& header) {
  if (!fits(payload)) return nullptr;
  const std::size_t capacity = buffer_.size();
  const std::size_t need = sizeof(Header) + padded(payload);
  std::size_t head = head_.load(std::memory_order_relaxed);
  std::size_t position = head % capacity;
  if (position + need > capacity) {
    // No room before the end: the wrap goes out on its own, so that the message waits only
    // for the consumer, never for a wrap and itself to fit at once.
    const std::size_t skip = capacity - position;
    if (std::max(skip, sizeof(Header)) > free_bytes(head)) return nullptr;
    if (skip >= sizeof(Header)) {
      Header wrap;
      wrap.size = kWrap;
      std::memcpy(buffer_.data() + position, &wrap, sizeof wrap);
    }
    head += skip;
    head_.store(head, std::memory_order_release);
    pending_head_ = head;
    position = 0;
  }
  if (need + sizeof(Header) > free_bytes(head)) return nullptr;
  Header stamped = header;
  stamped.size = static_cast<std::uint32_t>(payload);
  std::memcpy(buffer_.data() + position, &stamped, sizeof stamped);
  pending_head_ = head + need;
  return buffer_.data() + position + sizeof(Header);
}

}  // namespace omniflow
