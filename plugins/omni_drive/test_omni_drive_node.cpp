// omni_drive against drive_board_sim on the virtual bus (the CanFrames ports), for both
// protocols: start-up, setpoints through the codec, and every watchdog's time from fault to
// zero command.
#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <variant>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "drive_frames.hpp"
#include "graph_harness.hpp"

namespace {

/// A drive and its board with ideal motors, commanded fixed wheel speeds.
std::string bench_graph(const std::string& protocol, double duration_s,
                        const std::string& board_params = "", const std::string& drive_params = "",
                        const std::string& source_params = "") {
  return fmt::format(R"(
scheduler: {{base_rate_hz: 1000, duration_s: {}}}
nodes:
  - {{name: source, plugin: wheel_command_source, rate_hz: 100, deadline_s: 0,
     params: {{wheel1_rad_per_s: 5.0, wheel2_rad_per_s: -2.5, wheel3_rad_per_s: 12.25 {}}}}}
  - {{name: drive, plugin: omni_drive, rate_hz: 1000, deadline_s: 0,
     params: {{protocol: {} {}}}}}
  - {{name: board, plugin: drive_board_sim, rate_hz: 1000, deadline_s: 0,
     params: {{protocol: {} {}}}}}
connections:
  - source.command -> drive.command
  - drive.tx -> board.rx
  - {{from: board.tx, to: drive.rx, delay: true}}
)",
                     duration_s, source_params, protocol, drive_params, protocol, board_params);
}

using omniflow::drive::all_zero;
using omniflow::drive::setpoints_in;

/// The first time at or after `from_ns` at which the host's setpoints were all zero; -1: never.
std::int64_t first_zero_setpoint_ns(const omniflow::testing::RunOutcome& outcome,
                                    const std::string& protocol, std::int64_t from_ns) {
  for (const auto& tick : outcome.can_frames.at("drive.tx")) {
    if (tick.header.stamp_ns < from_ns) continue;
    const auto speeds = setpoints_in(tick, protocol);
    if (speeds && all_zero(*speeds)) return tick.header.stamp_ns;
  }
  return -1;
}

/// The first time at or after `from_ns` at which the board's motors were all at zero; -1: never.
std::int64_t first_zero_motor_ns(const omniflow::testing::RunOutcome& outcome,
                                 std::int64_t from_ns) {
  for (const auto& command : outcome.wheel_commands.at("board.motor_command")) {
    if (command.header.stamp_ns >= from_ns && all_zero(command.wheel_rad_per_s))
      return command.header.stamp_ns;
  }
  return -1;
}

/// True when the motors were driven again (the command's wheel 3 speed) at some tick after.
bool driven_again_after(const omniflow::testing::RunOutcome& outcome, std::int64_t from_ns) {
  for (const auto& command : outcome.wheel_commands.at("board.motor_command")) {
    if (command.header.stamp_ns >= from_ns && std::abs(command.wheel_rad_per_s[2] - 12.25) < 1e-3)
      return true;
  }
  return false;
}

constexpr std::int64_t kPeriodNs = 1'000'000;  // 1 kHz
constexpr std::int64_t kFaultAtNs = 500'000'000;

const omniflow::DriveStatus& last_status(const omniflow::testing::RunOutcome& outcome) {
  return outcome.drive_status.at("drive.status").back();
}

}  // namespace

TEST_CASE("the drives come up and follow the commands through either protocol") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome = omniflow::testing::run_graph(bench_graph(protocol, 1.0));
    REQUIRE(outcome.error.empty());
    const auto& motors = outcome.wheel_commands.at("board.motor_command");
    REQUIRE(motors.size() == 1000);
    // Operational well within the start-up time, then the motors get the command.
    std::size_t first_driven = motors.size();
    for (std::size_t i = 0; i < motors.size(); ++i) {
      if (motors[i].wheel_rad_per_s[0] != 0.0) {
        first_driven = i;
        break;
      }
    }
    CHECK(first_driven < 100);
    const auto& last = motors.back().wheel_rad_per_s;
    CHECK(last[0] == Approx(5.0).margin(1e-3));
    CHECK(last[1] == Approx(-2.5).margin(1e-3));
    CHECK(last[2] == Approx(12.25).margin(1e-3));
    // The measured speeds come back (ideal motors: the command, quantised by the protocol).
    const auto& speeds = outcome.wheel_speeds.at("drive.wheel_speeds");
    CHECK(speeds.size() > 800);
    CHECK(speeds.back().wheel_rad_per_s[2] == Approx(12.25).margin(0.01));
    const auto& status = outcome.drive_status.at("drive.status");
    REQUIRE(!status.empty());
    CHECK(status.back().state == omniflow::DriveLinkState::kOperational);
    CHECK(status.back().fault_flags == 0);
    CHECK(status.back().frames_malformed == 0);
    CHECK(status.back().safe_stops == 0);
  }
}

TEST_CASE("no fresh command from the graph: wheels to zero within two periods of the timeout") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    // The source's last command is at 0.49 s (100 Hz); the timeout is 50 ms.
    const auto outcome =
        omniflow::testing::run_graph(bench_graph(protocol, 1.0, "", "", ", silent_from_s: 0.5"));
    REQUIRE(outcome.error.empty());
    const std::int64_t last_command_ns = 490'000'000;
    const std::int64_t observable_ns = last_command_ns + 50'000'000;
    const std::int64_t zero_ns = first_zero_setpoint_ns(outcome, protocol, last_command_ns);
    CHECK(zero_ns > last_command_ns + 49'000'000);  // not early: the timeout is honoured
    CHECK(zero_ns - observable_ns <= 2 * kPeriodNs);
    CHECK(first_zero_motor_ns(outcome, last_command_ns) - zero_ns <= kPeriodNs);
    CHECK((last_status(outcome).fault_flags_seen & omniflow::kDriveFaultCommandTimeout) != 0);
  }
}

TEST_CASE("a board that dies: safe stop within two periods of the feedback timeout") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome =
        omniflow::testing::run_graph(bench_graph(protocol, 1.0, ", die_at_s: 0.5"));
    REQUIRE(outcome.error.empty());
    // The last feedback left at 0.499 s and arrived at 0.500 s; the timeout is 5 ms.
    const std::int64_t observable_ns = kFaultAtNs + 5'000'000;
    const std::int64_t zero_ns = first_zero_setpoint_ns(outcome, protocol, kFaultAtNs);
    CHECK(zero_ns > kFaultAtNs + 4'000'000);
    CHECK(zero_ns - observable_ns <= 2 * kPeriodNs);
    const auto& status = last_status(outcome);
    CHECK(status.state == omniflow::DriveLinkState::kSafeStop);
    CHECK((status.fault_flags & omniflow::kDriveFaultFeedbackTimeout) != 0);
    CHECK(status.safe_stops == 1);
    CHECK(status.recoveries == 0);
    CHECK(!driven_again_after(outcome, kFaultAtNs));
  }
}

TEST_CASE("lost feedback: safe stop, then automatic recovery once it flows again") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome = omniflow::testing::run_graph(
        bench_graph(protocol, 1.5, ", mute_at_s: 0.5, mute_for_s: 0.02"));
    REQUIRE(outcome.error.empty());
    const std::int64_t zero_ns = first_zero_setpoint_ns(outcome, protocol, kFaultAtNs);
    CHECK(zero_ns - (kFaultAtNs + 5'000'000) <= 2 * kPeriodNs);
    const auto& status = last_status(outcome);
    CHECK(status.state == omniflow::DriveLinkState::kOperational);
    CHECK(status.safe_stops == 1);
    CHECK(status.recoveries == 1);
    // Back no sooner than the recovery time (0.1 s) after the frames return at 0.52 s.
    CHECK(driven_again_after(outcome, 620'000'000));
    for (const auto& command : outcome.wheel_commands.at("board.motor_command")) {
      const auto t = command.header.stamp_ns;
      if (t > zero_ns && t < 520'000'000 + 100'000'000) CHECK(all_zero(command.wheel_rad_per_s));
    }
  }
}

TEST_CASE("bus-off: safe stop at once, automatic recovery when the bus is back") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    // 0.2 s off: long enough for the drives' own watchdogs to fire, so the host must also
    // reset their faults (for CiA 402, reading 0x603F: the EMCY was sent while the bus was off).
    const auto outcome = omniflow::testing::run_graph(
        bench_graph(protocol, 2.0, ", bus_off_at_s: 0.5, bus_off_for_s: 0.2"));
    REQUIRE(outcome.error.empty());
    // The error frame reaches the host one period later (the bus's delayed edge).
    const std::int64_t observable_ns = kFaultAtNs + kPeriodNs;
    const std::int64_t zero_ns = first_zero_setpoint_ns(outcome, protocol, kFaultAtNs);
    CHECK(zero_ns - observable_ns <= 2 * kPeriodNs);
    const auto& status = last_status(outcome);
    CHECK((status.fault_flags_seen & omniflow::kDriveFaultBusOff) != 0);
    CHECK(status.state == omniflow::DriveLinkState::kOperational);
    CHECK(status.recoveries == 1);
    CHECK(driven_again_after(outcome, 700'000'000));
  }
}

TEST_CASE("a stalled motor is the drive's fault: safe stop, latched") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome = omniflow::testing::run_graph(
        bench_graph(protocol, 1.5, ", stall_wheel: 2, stall_at_s: 0.5"));
    REQUIRE(outcome.error.empty());
    const auto& status = last_status(outcome);
    CHECK(status.state == omniflow::DriveLinkState::kSafeStop);
    CHECK((status.fault_flags & omniflow::kDriveFaultDriveReported) != 0);
    CHECK(status.recoveries == 0);
    // The board detects the stall after 0.1 s and stops all three motors itself.
    const std::int64_t stopped_ns = first_zero_motor_ns(outcome, kFaultAtNs);
    CHECK(stopped_ns >= kFaultAtNs + 100'000'000);
    CHECK(stopped_ns <= kFaultAtNs + 100'000'000 + 2 * kPeriodNs);
    CHECK(!driven_again_after(outcome, stopped_ns));
  }
}

TEST_CASE("occasional lost frames and a few ticks of latency are not faults") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    for (const std::string fault : {", drop_probability: 0.05", ", delay_ticks: 3"}) {
      CAPTURE(fault);
      const auto outcome = omniflow::testing::run_graph(bench_graph(protocol, 2.0, fault));
      REQUIRE(outcome.error.empty());
      const auto& status = last_status(outcome);
      CHECK(status.safe_stops == 0);
      CHECK(status.state == omniflow::DriveLinkState::kOperational);
    }
  }
}

TEST_CASE("error passive: safe stop at once, driving again after the recovery time") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome =
        omniflow::testing::run_graph(bench_graph(protocol, 1.0, ", error_passive_at_s: 0.5"));
    REQUIRE(outcome.error.empty());
    const std::int64_t zero_ns = first_zero_setpoint_ns(outcome, protocol, kFaultAtNs);
    CHECK(zero_ns - (kFaultAtNs + kPeriodNs) <= 2 * kPeriodNs);
    const auto& status = last_status(outcome);
    CHECK((status.fault_flags_seen & omniflow::kDriveFaultErrorPassive) != 0);
    CHECK(status.recoveries == 1);
    // Held for five periods after the report, then for the recovery time (0.1 s).
    for (const auto& command : outcome.wheel_commands.at("board.motor_command")) {
      const auto t = command.header.stamp_ns;
      if (t > zero_ns && t < kFaultAtNs + 105'000'000) CHECK(all_zero(command.wheel_rad_per_s));
    }
    CHECK(driven_again_after(outcome, kFaultAtNs + 107'000'000));
  }
}

TEST_CASE("malformed frames from the drives are counted and ignored, never applied") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto outcome =
        omniflow::testing::run_graph(bench_graph(protocol, 2.0, ", corrupt_probability: 0.02"));
    REQUIRE(outcome.error.empty());
    const auto& status = last_status(outcome);
    CHECK(status.frames_malformed > 20);
    CHECK(status.safe_stops == 0);
    // Every speed the filter got is one the board measured (standing, then the command):
    // nothing decoded from a short frame.
    std::size_t driving = 0;
    for (const auto& speeds : outcome.wheel_speeds.at("drive.wheel_speeds")) {
      const double w = speeds.wheel_rad_per_s[2];
      CHECK((w == 0.0 || std::abs(w - 12.25) < 0.01));
      if (w != 0.0) ++driving;
    }
    CHECK(driving > 1500);
  }
}
