// The navigation graph with its drives on CAN (graphs/warehouse_sim_can.yaml): the tour through
// either drive protocol as the default graph drives it, a bus-off survived mid-tour, a board
// that dies stops the robot and fails the run, and a recorded run replays bit for bit.
#include <cmath>

#include <fmt/format.h>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {
using Catch::Contains;
using omniflow::testing::run_cli;
const std::filesystem::path kGraph =
    std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim_can.yaml";

std::vector<std::string> with_protocol(const std::string& protocol,
                                       std::vector<std::string> overrides) {
  overrides.push_back("drive.protocol=" + protocol);
  overrides.push_back("board.protocol=" + protocol);
  overrides.push_back("mission.report_png=''");
  return overrides;
}

}  // namespace

TEST_CASE("the tour through the drive protocols reaches every goal with no collision") {
#ifdef OMNIFLOW_SANITIZE_BUILD
  const std::vector<std::string> protocols{"cia402"};
#else
  const std::vector<std::string> protocols{"stm32", "cia402"};
#endif
  for (const auto& protocol : protocols) {
    CAPTURE(protocol);
    const auto outcome = omniflow::testing::run_graph_file(kGraph, with_protocol(protocol, {}));
    REQUIRE(outcome.error.empty());
    CHECK(outcome.reason == omniflow::StopReason::kFinished);
    CHECK(outcome.scalars.count("robot.collisions") == 0);
    const auto& status = outcome.drive_status.at("drive.status").back();
    CHECK(status.state == omniflow::DriveLinkState::kOperational);
    CHECK(status.fault_flags_seen == 0);
    CHECK(status.frames_malformed == 0);
    // The filter had the encoders through the drives at their full rate.
    CHECK(outcome.wheel_speeds.at("drive.wheel_speeds").size() + 100 >
          outcome.poses.at("robot.true_pose").size());
  }
}

TEST_CASE("a bus-off mid-tour: safe stop, recovery with no operator, and the tour goes on") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    std::string out;
    CHECK(run_cli(fmt::format("run -q {} --set drive.protocol={} --set board.protocol={} --set "
                              "board.bus_off_at_s=20 --set board.bus_off_for_s=0.3 --set "
                              "mission.report_png=\"''\"",
                              kGraph.string(), protocol, protocol),
                  out) == 0);
    CHECK_THAT(out, Contains("mission: 4 of 4 goals reached"));
    CHECK_THAT(out, Contains("1 safe stop(s), 1 recover(ies)"));
    CHECK_THAT(out, Contains("robot_sim: no collisions"));
  }
}

TEST_CASE("a board that dies stops the robot within the watchdog time, and the run fails") {
  const auto outcome = omniflow::testing::run_graph_file(
      kGraph, with_protocol("stm32", {"board.die_at_s=8", "scheduler.duration_s=10"}));
  REQUIRE(outcome.error.empty());
  const auto& truth = outcome.poses.at("robot.true_pose");
  // Moving before; still once the motors have run down (30 ms time constant, unpowered).
  const auto moved = [&](double from_s, double to_s) {
    const auto& a = truth.at(static_cast<std::size_t>(from_s * 1000.0));
    const auto& b = truth.at(static_cast<std::size_t>(to_s * 1000.0));
    return std::hypot(b.x_m - a.x_m, b.z_m - a.z_m);
  };
  CHECK(moved(7.0, 8.0) > 0.1);
  CHECK(moved(8.2, 9.99) < 0.002);
  const auto& status = outcome.drive_status.at("drive.status").back();
  CHECK(status.state == omniflow::DriveLinkState::kSafeStop);
  CHECK((status.fault_flags & omniflow::kDriveFaultFeedbackTimeout) != 0);
  CHECK(outcome.reason == omniflow::StopReason::kCompleted);  // the mission never finished
  // The mission gives each goal up after 5 s of safe stop: a failed run, that says why.
  std::string out;
  CHECK(run_cli(fmt::format("run -q {} --set board.die_at_s=8 --set scheduler.duration_s=60 "
                            "--set mission.report_png=\"''\"",
                            kGraph.string()),
                out) == 1);
  CHECK_THAT(out, Contains("mission: 0 of 4 goals reached"));
  CHECK_THAT(out, Contains("1. aisle 1 (10.00, 5.25): the drives stayed in safe stop after 13."));
  CHECK_THAT(out, Contains("4. home (2.00, 1.50): the drives stayed in safe stop"));
  CHECK_THAT(out, Contains("drives: 1 safe stop(s), 0 recover(ies), faults seen: feedback "
                           "timeout, heartbeat timeout; in safe stop at the end"));
}

TEST_CASE("a recorded run on the virtual bus replays bit for bit, the bus included") {
  for (const std::string protocol : {"stm32", "cia402"}) {
    CAPTURE(protocol);
    const auto log = omniflow::testing::make_temp_dir("can_replay") / "tour.mcap";
    std::string out;
    REQUIRE(run_cli(fmt::format("run -q {} --duration 15 --set drive.protocol={} --set "
                                "board.protocol={} --set mission.report_png=\"''\" --record {}",
                                kGraph.string(), protocol, protocol, log.string()),
                    out) == 0);
    for (int threads : {1, 2}) {
      CAPTURE(threads);
      CHECK(run_cli(fmt::format("replay {} --verify --threads {}", log.string(), threads), out) ==
            0);
      CHECK_THAT(out, Contains("sources from the log: map, robot, board"));
      CHECK_THAT(out, Contains("0 differ"));
    }
    // A changed drive parameter is located on the drive's stream that it changes.
    CHECK(run_cli(fmt::format("replay {} --verify --set drive.status_rate_hz=20", log.string()),
                  out) == 6);
    CHECK_THAT(out, Contains("first divergence: node 'drive', port 'status'"));
  }
}
