// From the graph to the wire: the STM32 setpoints of omni_drive in a realtime graph on a real
// CAN interface (vcan0 inside User Mode Linux: scripts/bench-can). No board answers, so the
// drive holds its wheels at zero, which changes nothing on this path. For each setpoint a listening
// socket receives, the latency is its kernel receive timestamp minus its tick's release time (the
// setpoint's cycle counter names the tick); a gap in a wheel's counters is a lost frame or a
// skipped tick.
//
//   build/bin/omniflow-bench-drive-latency [--seconds 60] [--interface vcan0]
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>
#include <vector>

#include "omniflow/diagnostics.hpp"
#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/scheduler.hpp"

namespace {

using namespace omniflow;

std::int64_t now_ns(clockid_t clock) {
  timespec ts{};
  clock_gettime(clock, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

struct Seen final {
  std::int64_t kernel_realtime_ns = 0;
  int wheel = 0;
  std::uint8_t counter = 0;
};

double percentile(std::vector<std::int64_t> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(values.size() - 1) + 0.5);
  return static_cast<double>(values[i]);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"omni_drive's setpoints from the graph to the wire, on a real CAN interface"};
  double seconds = 60.0;
  std::string interface = "vcan0";
  app.add_option("--seconds", seconds, "How long the graph runs")->check(CLI::Range(1.0, 3600.0));
  app.add_option("--interface", interface, "SocketCAN interface");
  CLI11_PARSE(app, argc, argv);

  std::string error;
  auto listener = drivers::SocketCanBus::open(interface, error);
  if (!listener) {
    std::cerr << "omniflow-bench-drive-latency: " << error << '\n';
    return 2;
  }
  (void)listener->set_filters({{drivers::stm32::kSetpointBaseId, 0x7FC}});  // 0x100-0x103
  // The listener runs at normal priority, below the control loop, and reads in batches: the
  // kernel stamps each frame on arrival, so a late read does not change what is measured, as
  // long as the buffer holds what arrives meanwhile (8 MiB: seconds of setpoints).
  if (const auto sized = listener->set_receive_buffer_bytes(8 << 20); !sized.ok)
    std::cerr << "omniflow-bench-drive-latency: " << sized.error << '\n';

  const std::string yaml = fmt::format(R"(
omniflow: 1
plugin_path: [{}]
scheduler: {{mode: realtime, base_rate_hz: 1000, duration_s: {}}}
nodes:
  - {{name: source, plugin: wheel_command_source, rate_hz: 100, deadline_s: 0,
     params: {{wheel1_rad_per_s: 5.0, wheel2_rad_per_s: -2.5, wheel3_rad_per_s: 12.25}}}}
  - {{name: drive, plugin: omni_drive, rate_hz: 1000, deadline_s: 0,
     params: {{protocol: stm32, bus: {}}}}}
connections:
  - source.command -> drive.command
)",
                                       OMNIFLOW_FIXTURE_PLUGIN_DIR, seconds, interface);
  const auto file = std::filesystem::temp_directory_path() /
                    fmt::format("omniflow-drive-latency-{}.yaml", getpid());
  std::ofstream(file) << yaml;
  Diagnostics diagnostics;
  LoadedGraph loaded = load_graph(file, {}, diagnostics);
  std::filesystem::remove(file);
  if (!loaded.graph) {
    diagnostics.print(std::cerr);
    return 2;
  }
  Scheduler scheduler(std::move(*loaded.graph));
  if (Status s = scheduler.configure(); !s.is_ok()) {
    std::cerr << s.message() << '\n';
    return 2;
  }
  if (Status s = scheduler.start(); !s.is_ok()) {
    std::cerr << s.message() << '\n';
    return 2;
  }
  std::vector<Seen> seen;
  seen.reserve(static_cast<std::size_t>(seconds * 3000.0 * 1.1));
  std::atomic<bool> done{false};
  std::thread listen([&] {
    while (!done.load()) {
      const auto frame = listener->receive(20'000'000);
      if (!frame) continue;
      const auto decoded = drivers::stm32::decode(*frame);
      if (!decoded.message) continue;
      if (const auto* s = std::get_if<drivers::stm32::Setpoint>(&*decoded.message))
        seen.push_back({frame->timestamp_ns, s->wheel, s->counter});
    }
  });
  // Realtime minus monotonic, sampled together: kernel stamps are on CLOCK_REALTIME.
  const std::int64_t offset = now_ns(CLOCK_REALTIME) - now_ns(CLOCK_MONOTONIC);
  scheduler.run();
  done = true;
  listen.join();
  (void)scheduler.stop();

  const std::int64_t origin = scheduler.realtime_origin_ns() + offset;  // tick 0, realtime
  constexpr std::int64_t kPeriodNs = 1'000'000;
  std::vector<std::int64_t> latencies;
  std::array<int, 3> last_counter{-1, -1, -1};
  std::uint64_t gaps = 0;
  for (const Seen& s : seen) {
    // The latest tick at or before the frame whose cycle counter (mod 256) is the frame's.
    const std::int64_t k0 = (s.kernel_realtime_ns - origin) / kPeriodNs;
    const std::int64_t k = k0 - (((k0 - s.counter) % 256) + 256) % 256;
    latencies.push_back(s.kernel_realtime_ns - (origin + k * kPeriodNs));
    auto& last = last_counter[static_cast<std::size_t>(s.wheel - 1)];
    if (last >= 0) gaps += static_cast<std::uint8_t>(s.counter - last - 1);
    last = s.counter;
  }
  const auto expected = static_cast<std::uint64_t>(3 * scheduler.instants());
  fmt::print(
      "omni_drive (stm32) on {}, {:.0f} s at 1 kHz: {} setpoints expected, {} seen, {} missing "
      "in the counters; {} instants started late\n"
      "  release of the tick -> kernel receive: p50 {:.0f} us, p99 {:.0f} us, max {:.1f} ms\n",
      interface, seconds, expected, seen.size(), gaps, scheduler.late_instants(),
      percentile(latencies, 0.5) * 1e-3, percentile(latencies, 0.99) * 1e-3,
      percentile(latencies, 1.0) * 1e-6);
  return gaps == 0 ? 0 : 1;
}
