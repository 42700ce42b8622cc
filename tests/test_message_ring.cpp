// MessageRing: the hand-off the recorder and the DDS publisher share (message_ring.hpp).
#include <cstring>
#include <thread>

#include <catch2/catch.hpp>

#include "omniflow/message_ring.hpp"

using omniflow::MessageRing;

namespace {
MessageRing::Header stamp(std::uint32_t n) {
  MessageRing::Header header;
  header.tag = n % 7;
  header.sequence = n;
  header.time_ns = static_cast<std::int64_t>(n) * 1000;
  header.wall_ns = -static_cast<std::int64_t>(n);
  return header;
}
}  // namespace

TEST_CASE("ring: every message comes out once in order with its header across wraps") {
  MessageRing ring(1024);
  std::uint32_t next_in = 0, next_out = 0;
  std::size_t refused = 0;
  for (int round = 0; round < 500; ++round) {
    const std::size_t size = 1 + static_cast<std::size_t>((round * 37) % 200);
    for (int k = 0; k < 3; ++k) {
      std::uint8_t* slot = ring.reserve(size, stamp(next_in));
      if (slot == nullptr) {
        ++refused;
        break;
      }
      std::memset(slot, static_cast<int>(next_in & 0xFF), size);
      ring.commit();
      ++next_in;
    }
    ring.drain([&](const MessageRing::Header& header, std::span<const std::uint8_t> bytes) {
      CHECK(header.sequence == next_out);
      CHECK(header.tag == next_out % 7);
      CHECK(header.time_ns == static_cast<std::int64_t>(next_out) * 1000);
      CHECK(header.wall_ns == -static_cast<std::int64_t>(next_out));
      CHECK(bytes.front() == static_cast<std::uint8_t>(next_out & 0xFF));
      CHECK(bytes.back() == static_cast<std::uint8_t>(next_out & 0xFF));
      ++next_out;
    });
    CHECK(ring.empty());
  }
  CHECK(next_out == next_in);
  CHECK(next_in > 1000);
  CHECK(refused < 500);
}

TEST_CASE("ring: nothing is visible before commit") {
  MessageRing ring(256);
  std::uint8_t* slot = ring.reserve(16, stamp(1));
  REQUIRE(slot != nullptr);
  CHECK(ring.empty());
  CHECK(ring.drain([](const MessageRing::Header&, std::span<const std::uint8_t>) {}) == 0);
  ring.commit();
  CHECK_FALSE(ring.empty());
  CHECK(ring.drain([](const MessageRing::Header&, std::span<const std::uint8_t>) {}) == 1);
}

TEST_CASE("ring: a message larger than half the ring fits once the consumer catches up") {
  // The wrap is published on its own: a producer that waits for room never waits forever,
  // wherever the head happens to be when a large message comes.
  MessageRing ring(1024);
  const std::size_t large = 1024 - 2 * sizeof(MessageRing::Header);
  REQUIRE(ring.fits(large));
  CHECK_FALSE(ring.fits(large + 8));
  for (std::size_t offset = 8; offset < 1024; offset += 40) {
    std::uint8_t* small = ring.reserve(offset, stamp(0));
    if (small != nullptr) ring.commit();
    ring.drain([](const MessageRing::Header&, std::span<const std::uint8_t>) {});
    std::uint8_t* slot = ring.reserve(large, stamp(1));
    if (slot == nullptr) {
      // At most the wrap went out: the consumer takes it, and then the message fits.
      ring.drain([](const MessageRing::Header&, std::span<const std::uint8_t>) {});
      slot = ring.reserve(large, stamp(1));
    }
    INFO("offset " << offset);
    REQUIRE(slot != nullptr);
    ring.commit();
    std::size_t sizes = 0;
    ring.drain([&](const MessageRing::Header& header, std::span<const std::uint8_t> bytes) {
      CHECK(header.sequence == 1);
      sizes += bytes.size();
    });
    CHECK(sizes == large);
  }
  CHECK(ring.reserve(2000, stamp(0)) == nullptr);
}

TEST_CASE("ring: a producer and a consumer thread pass a million messages intact") {
  MessageRing ring(4096);
  constexpr std::uint32_t kCount = 1'000'000;
  std::uint32_t mismatches = 0, received = 0;
  std::thread consumer([&] {
    while (received < kCount) {
      ring.drain([&](const MessageRing::Header& header, std::span<const std::uint8_t> bytes) {
        std::uint32_t body = 0;
        std::memcpy(&body, bytes.data(), sizeof body);
        if (header.sequence != received || body != received || bytes.size() != 4 + received % 61)
          ++mismatches;
        ++received;
      });
    }
  });
  for (std::uint32_t n = 0; n < kCount; ++n) {
    const std::size_t size = 4 + n % 61;
    std::uint8_t* slot = nullptr;
    while ((slot = ring.reserve(size, stamp(n))) == nullptr)
      std::this_thread::yield();
    std::memcpy(slot, &n, sizeof n);
    ring.commit();
  }
  consumer.join();
  CHECK(received == kCount);
  CHECK(mismatches == 0);
}
