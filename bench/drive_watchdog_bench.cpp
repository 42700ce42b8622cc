// The drives' watchdogs, measured: for each fault, the time from the fault being observable (its
// timeout expired, or the bus's error frame arrived) to the host's zero setpoints on the bus, in
// control periods, over the timeouts' declared ranges and two control rates, for both protocols.
// And the other way round: a host that falls silent, and the board's motors at zero.
//
//   build/bin/omniflow-bench-drive-watchdogs
#include <fmt/format.h>

#include <fcntl.h>
#include <unistd.h>
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "board_model.hpp"
#include "drive_frames.hpp"
#include "drive_link.hpp"
#include "omniflow/diagnostics.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/scheduler.hpp"

namespace {

using namespace omniflow;

/// Keeps the drive's frames and the source's commands, by time.
class Observer final : public MessageObserver {
 public:
  explicit Observer(const ResolvedGraph& graph) : graph_(graph) {}
  void on_publish(int channel, std::int64_t /*time_ns*/, const void* message) override {
    const std::string name = graph_.channel_name(channel);
    if (name == "drive.tx") drive_tx.push_back(*static_cast<const CanFrames*>(message));
    if (name == "board.tx") board_tx.push_back(*static_cast<const CanFrames*>(message));
    if (name == "source.command")
      command_ns.push_back(static_cast<const WheelCommand*>(message)->header.stamp_ns);
  }
  std::vector<CanFrames> drive_tx;
  std::vector<CanFrames> board_tx;
  std::vector<std::int64_t> command_ns;

 private:
  const ResolvedGraph& graph_;
};

struct Case final {
  std::string fault;    ///< what is injected
  std::string timeout;  ///< the drive parameter swept ("" for none)
  std::string board;    ///< board parameters
  std::string source;   ///< source parameters
};

constexpr double kFaultAtS = 0.5;
constexpr std::int64_t kHeartbeatTimeoutNs = 50'000'000;  // omni_drive's default

/// Runs one case; returns (zero - observable, zero - injection) in ns, or nothing on failure.
std::optional<std::pair<std::int64_t, std::int64_t>> measure(const std::string& protocol,
                                                             double rate_hz, const Case& c,
                                                             double timeout_s) {
  const std::string timeout =
      c.timeout.empty() ? "" : fmt::format(", {}: {}", c.timeout, timeout_s);
  const std::string yaml =
      fmt::format(R"(
omniflow: 1
plugin_path: [{}]
scheduler: {{base_rate_hz: {}, duration_s: {}, mode: simulated}}
nodes:
  - {{name: source, plugin: wheel_command_source, rate_hz: 100, deadline_s: 0,
     params: {{wheel1_rad_per_s: 5.0, wheel2_rad_per_s: -2.5, wheel3_rad_per_s: 12.25 {}}}}}
  - {{name: drive, plugin: omni_drive, rate_hz: {}, deadline_s: 0,
     params: {{protocol: {} {}}}}}
  - {{name: board, plugin: drive_board_sim, rate_hz: {}, deadline_s: 0,
     params: {{protocol: {} {}}}}}
connections:
  - source.command -> drive.command
  - drive.tx -> board.rx
  - {{from: board.tx, to: drive.rx, delay: true}}
)",
                  OMNIFLOW_FIXTURE_PLUGIN_DIR, rate_hz, kFaultAtS + timeout_s + 0.5, c.source,
                  rate_hz, protocol, timeout, rate_hz, protocol, c.board);
  const auto file = std::filesystem::temp_directory_path() /
                    fmt::format("omniflow-drive-bench-{}.yaml", getpid());
  std::ofstream(file) << yaml;
  Diagnostics diagnostics;
  LoadedGraph loaded = load_graph(file, {}, diagnostics);
  std::filesystem::remove(file);
  if (!loaded.graph) {
    diagnostics.print(std::cerr);
    return std::nullopt;
  }
  Scheduler scheduler(std::move(*loaded.graph));
  Observer observer(scheduler.graph());
  scheduler.set_observer(&observer);
  if (!scheduler.configure().is_ok() || !scheduler.start().is_ok()) return std::nullopt;
  scheduler.run();
  {
    // The nodes' end-of-run summaries would break the table.
    std::fflush(stdout);
    const int saved = dup(STDOUT_FILENO);
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, STDOUT_FILENO);
    (void)scheduler.stop();
    std::fflush(stdout);
    dup2(saved, STDOUT_FILENO);
    close(null);
    close(saved);
  }

  const auto period_ns = static_cast<std::int64_t>(1e9 / rate_hz + 0.5);
  const auto fault_ns = static_cast<std::int64_t>(kFaultAtS * 1e9 + 0.5);
  const auto timeout_ns = static_cast<std::int64_t>(timeout_s * 1e9 + 0.5);
  // When the fault became observable to the host.
  std::int64_t observable_ns = -1;
  if (c.fault == "command stops") {
    std::int64_t last = -1;
    for (const auto t : observer.command_ns)
      last = std::max(last, t);
    observable_ns = last + timeout_ns;
  } else if (c.fault == "bus-off") {
    observable_ns = fault_ns + period_ns;  // the error frame, over the bus's delayed edge
  } else {
    // The board's last feedback and last status (or heartbeat) before the fault reach the host
    // one period later; whichever watchdog expires first makes the fault observable.
    std::int64_t last_feedback = -1;
    std::int64_t last_status = -1;
    for (const auto& tick : observer.board_tx) {
      if (tick.header.stamp_ns >= fault_ns) break;
      for (const auto& frame : tick.frames) {
        const bool status = protocol == "stm32" ? frame.id == drivers::stm32::kBoardStatusId
                                                : (frame.id & 0x780U) == 0x700U;
        (status ? last_status : last_feedback) = tick.header.stamp_ns;
      }
    }
    observable_ns = std::min(last_feedback + period_ns + timeout_ns,
                             last_status + period_ns + kHeartbeatTimeoutNs);
  }
  for (const auto& tick : observer.drive_tx) {
    if (tick.header.stamp_ns < fault_ns) continue;
    const auto speeds = drive::setpoints_in(tick, protocol);
    if (speeds && drive::all_zero(*speeds))
      return std::pair{tick.header.stamp_ns - observable_ns, tick.header.stamp_ns - fault_ns};
  }
  return std::nullopt;
}

/// The board's own watchdog: the host's frames until the fault, then silence. Returns (zero -
/// observable, zero - fault), observable being the host's last heartbeat or setpoint plus the
/// watchdog time, whichever comes first.
std::pair<std::int64_t, std::int64_t> board_stop_after_host_silent_ns(const std::string& protocol,
                                                                      double rate_hz,
                                                                      double watchdog_s) {
  struct Sink final : drivers::CanFrameSink {
    std::vector<drivers::CanFrame> frames;
    void send(const drivers::CanFrame& frame) override { frames.push_back(frame); }
  };
  drive_board::BoardParameters board_parameters;
  board_parameters.watchdog_timeout_ns = static_cast<std::int64_t>(watchdog_s * 1e9 + 0.5);
  auto board = protocol == "stm32" ? drive_board::make_stm32_board(board_parameters)
                                   : drive_board::make_cia402_drives(board_parameters);
  auto host = protocol == "stm32" ? drive::make_stm32_link() : drive::make_cia402_link({});
  const auto period_ns = static_cast<std::int64_t>(1e9 / rate_hz + 0.5);
  const auto fault_ns = static_cast<std::int64_t>(kFaultAtS * 1e9 + 0.5);
  Sink to_board;
  Sink to_host;
  std::int64_t last_heartbeat = -1;
  std::int64_t last_setpoint = -1;
  for (std::int64_t now = 0; now < 2 * fault_ns; now += period_ns) {
    for (const auto& frame : to_host.frames)
      host->receive(frame, now);
    to_host.frames.clear();
    to_board.frames.clear();
    if (now < fault_ns) host->send_cycle(now, {5.0, -2.5, 12.25}, false, to_board);
    for (const auto& frame : to_board.frames) {
      const bool heartbeat = protocol == "stm32"
                                 ? frame.id == drivers::stm32::kHostHeartbeatId
                                 : frame.id == drivers::cia402::kHeartbeatBase + 127;
      (heartbeat ? last_heartbeat : last_setpoint) = now;
      board->receive(frame, now);
    }
    const auto command = board->motor_command();
    board->step(now, command, static_cast<double>(period_ns) * 1e-9, to_host);
    if (now >= fault_ns && drive::all_zero(board->motor_command())) {
      const std::int64_t observable =
          std::min(last_heartbeat, last_setpoint) + board_parameters.watchdog_timeout_ns;
      return {now - observable, now - fault_ns};
    }
  }
  return {-1, -1};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The drives' watchdogs: time from fault to zero command"};
  CLI11_PARSE(app, argc, argv);
  const std::vector<Case> cases{
      {"command stops", "command_timeout_s", "", ", silent_from_s: 0.5"},
      {"board dies", "feedback_timeout_s", ", die_at_s: 0.5", ""},
      {"feedback lost 0.1 s", "feedback_timeout_s", ", mute_at_s: 0.5, mute_for_s: 0.1", ""},
      {"bus-off 0.2 s", "", ", bus_off_at_s: 0.5, bus_off_for_s: 0.2", ""},
  };
  const std::map<std::string, std::vector<double>> sweeps{
      {"command_timeout_s", {0.015, 0.05, 0.2, 10.0}},
      {"feedback_timeout_s", {0.001, 0.005, 0.02, 0.1}},
      {"", {0.0}},
  };
  fmt::print("{:<8} {:>7} {:<22} {:<26} {:>20} {:>18}\n", "protocol", "rate", "fault", "timeout",
             "zero after observable", "zero after fault");
  int worst_periods = 0;
  bool failed = false;
  for (const std::string protocol : {"stm32", "cia402"}) {
    for (const double rate_hz : {1000.0, 500.0}) {
      const double period_ms = 1000.0 / rate_hz;
      for (const Case& c : cases) {
        for (const double timeout_s : sweeps.at(c.timeout)) {
          // The feedback timeout must be at least a period (the node refuses less).
          if (c.timeout == "feedback_timeout_s" && timeout_s * rate_hz < 1.0) continue;
          const auto result = measure(protocol, rate_hz, c, timeout_s);
          const std::string label =
              c.timeout.empty() ? "-" : fmt::format("{} = {} s", c.timeout, timeout_s);
          if (!result) {
            fmt::print("{:<8} {:>5} Hz {:<22} {:<26} {:>20}\n", protocol, rate_hz, c.fault, label,
                       "NEVER");
            failed = true;
            continue;
          }
          const double periods = static_cast<double>(result->first) * 1e-6 / period_ms;
          worst_periods = std::max(worst_periods, static_cast<int>(std::ceil(periods)));
          fmt::print("{:<8} {:>5} Hz {:<22} {:<26} {:>11.1f} period(s) {:>15.1f} ms\n", protocol,
                     rate_hz, c.fault, label, periods, static_cast<double>(result->second) * 1e-6);
        }
      }
      for (const double watchdog_s : {0.02, 0.05, 0.2}) {
        const auto [after_observable, after_fault] =
            board_stop_after_host_silent_ns(protocol, rate_hz, watchdog_s);
        const double periods = static_cast<double>(after_observable) * 1e-6 / period_ms;
        fmt::print(
            "{:<8} {:>5} Hz {:<22} {:<26} {:>11.1f} period(s) {:>15.1f} ms  (the board's "
            "motors)\n",
            protocol, rate_hz, "host falls silent",
            fmt::format("board watchdog = {} s", watchdog_s), periods,
            static_cast<double>(after_fault) * 1e-6);
        if (after_fault < 0) failed = true;
        worst_periods = std::max(worst_periods, static_cast<int>(std::ceil(periods)));
      }
    }
  }
  fmt::print(
      "worst: zero command {} control period(s) after the fault was observable "
      "(goal: at most 2)\n",
      worst_periods);
  return failed || worst_periods > 2 ? 1 : 0;
}
