// A wait-free hand-off of the newest value from one producer thread to one consumer thread
// (a triple buffer): the producer never waits for the consumer, the consumer never waits for
// the producer, and a value the consumer did not take before the next one arrived is counted
// as dropped. Used between a camera's capture thread and the graph's tick.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <utility>

namespace omniflow::drivers {

template <class T>
class LatestValue final {
 public:
  /// Every slot starts as a copy of `initial`, so buffers can be sized once, before threads run.
  explicit LatestValue(const T& initial = T{}) : slots_{initial, initial, initial} {}

  /// The producer's slot, to fill before publish().
  T& back() { return slots_[back_]; }

  /// Makes back() the newest value; the previous newest, if never taken, counts as dropped.
  void publish() {
    const std::uint8_t previous =
        middle_.exchange(static_cast<std::uint8_t>(back_ | kFresh), std::memory_order_acq_rel);
    if (previous & kFresh) dropped_.fetch_add(1, std::memory_order_relaxed);
    back_ = previous & kIndex;
    published_.fetch_add(1, std::memory_order_relaxed);
  }

  /// Takes the newest value if one arrived since the last take; returns nullptr otherwise. The
  /// pointer stays valid, and the value unchanged, until the next take().
  T* take() {
    if (!(middle_.load(std::memory_order_acquire) & kFresh)) return nullptr;
    const std::uint8_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = previous & kIndex;
    return &slots_[front_];
  }

  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }
  std::uint64_t published() const { return published_.load(std::memory_order_relaxed); }

 private:
  static constexpr std::uint8_t kIndex = 0x3;
  static constexpr std::uint8_t kFresh = 0x4;
  std::array<T, 3> slots_;
  std::uint8_t back_ = 0;                // producer only
  std::uint8_t front_ = 1;               // consumer only
  std::atomic<std::uint8_t> middle_{2};  // index | kFresh
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> published_{0};
};

}  // namespace omniflow::drivers
