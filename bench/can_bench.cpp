// Three drives at a fixed rate on a real SocketCAN interface (vcan0 inside User Mode Linux:
// scripts/bench-can): frames lost, and the latency from just before the host's write() to the
// kernel's receive timestamp at the drives' socket, p50 / p99 / max. This is the driver layer
// alone (no graph yet: the drive node is the rest of issue 14).
#include <time.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace {

std::int64_t realtime_ns() {
  timespec now{};
  clock_gettime(CLOCK_REALTIME, &now);
  return static_cast<std::int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec;
}

double percentile(std::vector<std::int64_t>& values, double p) {
  if (values.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(p * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return static_cast<double>(values[k]) * 1e-3;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"omniflow-bench-can: three wheel setpoints per period on a SocketCAN interface"};
  std::string interface = "vcan0";
  std::string protocol = "stm32";
  double seconds = 60.0;
  double rate_hz = 1000.0;
  app.add_option("--interface", interface, "CAN interface (vcan0 in User Mode Linux)");
  app.add_option("--protocol", protocol, "stm32 or cia402")
      ->check(CLI::IsMember({"stm32", "cia402"}));
  app.add_option("--seconds", seconds, "how long")->check(CLI::Range(0.1, 3600.0));
  app.add_option("--rate", rate_hz, "setpoint rate, Hz")->check(CLI::Range(1.0, 10000.0));
  CLI11_PARSE(app, argc, argv);

  std::string error;
  auto host = omniflow::drivers::SocketCanBus::open(interface, error);
  if (!host) {
    fmt::print(stderr, "omniflow-bench-can: {}\n", error);
    return 1;
  }
  auto drives = omniflow::drivers::SocketCanBus::open(interface, error);
  if (!drives) {
    fmt::print(stderr, "omniflow-bench-can: {}\n", error);
    return 1;
  }
  const auto period_ns = static_cast<std::int64_t>(1e9 / rate_hz);
  const auto periods = static_cast<std::int64_t>(seconds * rate_hz);
  // Send time of each (wheel, 8-bit counter): latency under 256 periods is matched exactly.
  std::array<std::array<std::int64_t, 256>, 3> sent_at{};
  std::vector<std::int64_t> latency;
  latency.reserve(static_cast<std::size_t>(periods * 3));
  std::uint64_t sent = 0, received = 0, send_failures = 0;
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  auto drain = [&](std::int64_t wait_ns) {
    while (auto frame = drives->receive(wait_ns)) {
      wait_ns = 0;
      int wheel = 0;
      std::uint8_t counter = 0;
      if (protocol == "stm32") {
        const auto decoded = omniflow::drivers::stm32::decode(*frame);
        if (!decoded.message) continue;
        const auto& setpoint = std::get<omniflow::drivers::stm32::Setpoint>(*decoded.message);
        wheel = setpoint.wheel;
        counter = setpoint.counter;
      } else {
        wheel = static_cast<int>(frame->id - omniflow::drivers::cia402::kRpdo1Base);
        const auto decoded =
            omniflow::drivers::cia402::decode_rpdo1(*frame, static_cast<std::uint8_t>(wheel));
        if (!decoded.value) continue;
        counter = static_cast<std::uint8_t>(decoded.value->target_velocity & 0xFF);
      }
      ++received;
      latency.push_back(frame->timestamp_ns -
                        sent_at[static_cast<std::size_t>(wheel - 1)][counter]);
    }
  };
  for (std::int64_t k = 0; k < periods; ++k) {
    const auto counter = static_cast<std::uint8_t>(k & 0xFF);
    for (int wheel = 1; wheel <= 3; ++wheel) {
      std::optional<omniflow::drivers::CanFrame> frame;
      if (protocol == "stm32") {
        frame = omniflow::drivers::stm32::encode(omniflow::drivers::stm32::Setpoint{
            wheel, 0.001 * static_cast<double>(k % 1000), counter});
      } else {
        // The counter rides in the target velocity's low byte, so that the receiver can match.
        frame = omniflow::drivers::cia402::encode_rpdo1(
            static_cast<std::uint8_t>(wheel),
            {omniflow::drivers::cia402::kEnableOperation, static_cast<std::int32_t>(k)});
      }
      sent_at[static_cast<std::size_t>(wheel - 1)][counter] = realtime_ns();
      if (host->send(*frame).ok) {
        ++sent;
      } else {
        ++send_failures;
      }
    }
    drain(0);
    next.tv_nsec += period_ns;
    while (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
  }
  drain(100'000'000);
  fmt::print("{} on {}: {} periods at {:.0f} Hz, 3 drives\n", protocol, interface, periods,
             rate_hz);
  fmt::print(
      "| frames sent | refused by send | received | lost | latency p50 us | p99 us | max us |\n");
  fmt::print("|---|---|---|---|---|---|---|\n");
  const double max_us =
      latency.empty()
          ? 0.0
          : static_cast<double>(*std::max_element(latency.begin(), latency.end())) * 1e-3;
  const double p99 = percentile(latency, 0.99);
  const double p50 = percentile(latency, 0.50);
  fmt::print("| {} | {} | {} | {} | {:.1f} | {:.1f} | {:.1f} |\n", sent, send_failures, received,
             sent - received, p50, p99, max_us);
  return sent == received && send_failures == 0 ? 0 : 1;
}
