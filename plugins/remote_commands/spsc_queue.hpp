// A bounded single-producer single-consumer queue of trivially copyable items: one thread
// pushes, another pops, neither waits nor allocates.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <optional>
#include <type_traits>

namespace omniflow::remote {

template <class T, std::size_t Capacity>
class SpscQueue final {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  /// False when full: the item is not queued.
  bool push(const T& item) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_.load(std::memory_order_acquire) == Capacity) return false;
    items_[head % Capacity] = item;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }
  std::optional<T> pop() {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return std::nullopt;
    const T item = items_[tail % Capacity];
    tail_.store(tail + 1, std::memory_order_release);
    return item;
  }

 private:
  std::array<T, Capacity> items_{};
  std::atomic<std::size_t> head_{0};
  std::atomic<std::size_t> tail_{0};
};

}  // namespace omniflow::remote
