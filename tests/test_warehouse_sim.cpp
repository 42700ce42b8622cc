// The known-map graph (graphs/warehouse_sim.yaml) end to end: the simulated TOMR reaches every goal
// of the warehouse tour without touching a rack, tracks the plan within the 2 cm, writes
// its picture, and repeats bit for bit at any thread count. The figures are recomputed here from
// the streams, independently of the mission node's own report.
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "graph_harness.hpp"
#include "omniflow/planar_geometry.hpp"

namespace {
const std::filesystem::path kGraph =
    std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml";

double distance_to_segment(const omniflow::Waypoint& a, const omniflow::Waypoint& b, double x,
                           double z) {
  const auto q = omniflow::closest_point_on_segment({a.x_m, a.z_m}, {b.x_m, b.z_m}, {x, z});
  return std::hypot(x - q.x, z - q.z);
}
}  // namespace

TEST_CASE(
    "the warehouse tour: every goal reached, no collision, RMSE(track) under 2 cm, on several "
    "seeds") {
  const auto picture = omniflow::testing::make_temp_dir("warehouse") / "run.png";
#ifdef OMNIFLOW_SANITIZE_BUILD
  const int seeds[] = {7};
#else
  const int seeds[] = {7, 1, 3, 10};  // the graph's own, and others
#endif
  for (const int seed : seeds) {
    INFO("seed " << seed);
    const auto outcome = omniflow::testing::run_graph_file(
        kGraph, {"mission.report_png=" + picture.string(), fmt::format("scheduler.seed={}", seed)});
    REQUIRE(outcome.error.empty());
    CHECK(outcome.reason == omniflow::StopReason::kFinished);
    CHECK_THAT(outcome.scheduler->finished_by(), Catch::Contains("4 of 4 goals reached"));
    CHECK(outcome.scalars.count("robot.collisions") == 0);

    // Every goal was visited: the true trajectory passes within 5 cm of it.
    const auto& truth = outcome.poses.at("robot.true_pose");
    for (auto [x, z] : {std::pair{10.0, 5.25}, {19.0, 12.25}, {27.0, 17.0}, {2.0, 1.5}}) {
      double closest = std::numeric_limits<double>::infinity();
      for (const auto& p : truth)
        closest = std::min(closest, std::hypot(p.x_m - x, p.z_m - z));
      INFO("goal (" << x << ", " << z << ")");
      CHECK(closest < 0.05);
    }

    // Eq. 11 against the whole plan in force, sampled at the tracker's 100 Hz while it tracks.
    const auto& paths = outcome.paths.at("planner.path");
    const auto& status = outcome.tracking.at("controller.status");
    double sum = 0.0;
    std::size_t samples = 0;
    std::size_t plan = 0;
    for (const auto& s : status) {
      while (plan + 1 < paths.size() &&
             paths[plan + 1].header.stamp_ns + 50'000'000 <= s.header.stamp_ns)
        ++plan;
      if (s.state != omniflow::TrackingState::kTranslating &&
          s.state != omniflow::TrackingState::kRotating)
        continue;
      const auto& p = truth[static_cast<std::size_t>(s.header.stamp_ns / 1'000'000)];
      REQUIRE(p.header.stamp_ns == s.header.stamp_ns);
      const auto& w = paths[plan].waypoints;
      double nearest = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k + 1 < w.size(); ++k)
        nearest = std::min(nearest, distance_to_segment(w[k], w[k + 1], p.x_m, p.z_m));
      sum += nearest * nearest;
      ++samples;
    }
    // One sample per 100 Hz status while the plan is followed: all but the instants between a
    // goal reached and the next plan.
    REQUIRE(samples > 10000);
    CHECK(samples <= status.size());
    CHECK(static_cast<double>(samples) > 0.95 * static_cast<double>(status.size()));
    const double rmse_track = std::sqrt(sum / static_cast<double>(samples));
    INFO("RMSE(track) = " << rmse_track << " m over " << samples << " samples");
    CHECK(rmse_track < 0.02);

    // The filter agrees with the truth to about the pose sensor's noise and drift.
    const auto& estimate = outcome.poses.at("filter.estimate");
    double estimation = 0.0;
    for (const auto& e : estimate) {
      const auto& p = truth[static_cast<std::size_t>(e.header.stamp_ns / 1'000'000)];
      estimation += std::pow(e.x_m - p.x_m, 2) + std::pow(e.z_m - p.z_m, 2);
    }
    CHECK(std::sqrt(estimation / static_cast<double>(estimate.size())) < 0.015);

    const cv::Mat image = cv::imread(picture.string());
    REQUIRE(!image.empty());
    CHECK(image.cols == 1500);
    CHECK(image.rows == 1000);
  }
}

TEST_CASE("up to the wheels' limit, the tour reaches every goal with no collision") {
  // The limit is the controller's own: what `check` refuses beyond (eq. 6 and the wheels' top
  // speed in config/robot.yaml), read from its error message.
  std::string out;
  REQUIRE(omniflow::testing::run_cli(
              "check " + kGraph.string() + " --set controller.speed_m_per_s=10", out) == 3);
  const auto at = out.find("allows at most ");
  REQUIRE(at != std::string::npos);
  const double limit = std::stod(out.substr(at + 15));
  // Eq. 6 for the wheels of config/robot.yaml: forward lies between two wheels.
  const YAML::Node robot =
      YAML::LoadFile(std::string(OMNIFLOW_SOURCE_DIR) + "/config/robot.yaml")["wheel"];
  CHECK(limit == Approx(robot["radius_m"].as<double>() * robot["max_speed_rad_per_s"].as<double>() /
                        std::cos(std::numbers::pi / 6))
                     .epsilon(1e-4));
  CHECK(omniflow::testing::run_cli(
            "check " + kGraph.string() + " --set controller.speed_m_per_s=" + std::to_string(limit),
            out) == 0);
#ifdef OMNIFLOW_SANITIZE_BUILD
  const std::vector<std::pair<double, int>> runs = {{limit, 1}};
#else
  const std::vector<std::pair<double, int>> runs = {{0.9, 1}, {1.0, 3}, {limit, 1}, {limit, 3}};
#endif
  for (const auto& [speed, seed] : runs) {
    INFO("speed " << speed << " m/s, seed " << seed);
    const auto outcome = omniflow::testing::run_graph_file(
        kGraph, {"mission.report_png=''", fmt::format("controller.speed_m_per_s={}", speed),
                 fmt::format("scheduler.seed={}", seed)});
    REQUIRE(outcome.error.empty());
    CHECK_THAT(outcome.scheduler->finished_by(), Catch::Contains("4 of 4 goals reached"));
    CHECK(outcome.scalars.count("robot.collisions") == 0);
    // It did drive that fast: the true speed over 10 ms reaches 95 % of the speed asked for.
    const auto& truth = outcome.poses.at("robot.true_pose");
    double fastest = 0.0;
    for (std::size_t k = 10; k < truth.size(); k += 10) {
      fastest = std::max(
          fastest,
          std::hypot(truth[k].x_m - truth[k - 10].x_m, truth[k].z_m - truth[k - 10].z_m) / 0.01);
    }
    CHECK(fastest > 0.95 * speed);
  }
}

TEST_CASE("at the wheels' limit the filter's slip states keep the NIS gate consistent") {
  // The simulator's slip is correlated over 0.5 s; config/robot.yaml gives the filter the same
  // slip, which it estimates as three more states. The gate's nominal share is 0.1 %; measured
  // 0.14 % at 2 % slip and at 10 % (seeds 1-10, plugins/kalman_filter/README.md). The paper's
  // six states (filter.slip_stddev=0) trust the wheels as they speed up: 4.9 % rejected at 2 %
  // slip, and restarts.
  auto rejected_share = [](const std::string& out, int& restarts) {
    const auto at = out.find(" pose and ");
    REQUIRE(at != std::string::npos);
    const auto begin = out.rfind(' ', at - 1) + 1;
    const double poses = std::stod(out.substr(begin, at - begin));
    const auto updates = out.find("wheel updates, ", at);
    const double rejected = std::stod(out.substr(updates + 15));
    restarts = std::stoi(out.substr(out.find("rejected by the NIS gate, ", updates) + 26));
    return rejected / (poses + rejected);
  };
  const std::string run = "run -q " + kGraph.string() +
                          " --set controller.speed_m_per_s=1.1547 --set mission.report_png=\"''\"";
  std::string modelled, heavy, paper;
  REQUIRE(omniflow::testing::run_cli(run, modelled) == 0);
  // At 10 % slip the tracker may give a goal up (it is not told the slip); the estimate is
  // what is under test here.
  omniflow::testing::run_cli(
      run + " --set robot.slip_stddev=0.1 --set filter.slip_stddev=0.1 --duration 120", heavy);
  omniflow::testing::run_cli(run + " --set filter.slip_stddev=0", paper);
  int restarts_modelled = 0, restarts_heavy = 0, restarts_paper = 0;
  const double share_modelled = rejected_share(modelled, restarts_modelled);
  const double share_heavy = rejected_share(heavy, restarts_heavy);
  const double share_paper = rejected_share(paper, restarts_paper);
  INFO("rejected: " << 100 * share_modelled << " % with slip states, " << 100 * share_heavy
                    << " % at 10 % slip, " << 100 * share_paper
                    << " % with the paper's six states; restarts " << restarts_modelled << ", "
                    << restarts_heavy << " and " << restarts_paper);
  CHECK(share_modelled < 0.003);
  CHECK(restarts_modelled == 0);
  CHECK(share_heavy < 0.003);
  CHECK(restarts_heavy == 0);
  CHECK(share_paper > 3 * share_modelled);
}

TEST_CASE("a goal reached after a collision is not counted as reached, and the run fails") {
  // An inflation far thinner than the footprint plans paths that brush the racks.
  std::string out;
  CHECK(omniflow::testing::run_cli("run -q " + kGraph.string() +
                                       " --set planner.inflation_radius_m=0.1 --set "
                                       "mission.report_png=\"''\" --duration 60",
                                   out) == 1);
  CHECK_THAT(out, Catch::Contains("mission: 0 of 4 goals reached, 1 more after a collision"));
  CHECK_THAT(out, Catch::Contains("1 collision(s) on the way"));
}

TEST_CASE("the warehouse tour is bit-identical with one thread and with two") {
#ifdef OMNIFLOW_SANITIZE_BUILD
  const std::string duration = "scheduler.duration_s=60";  // the first goal and part of the second
#else
  const std::string duration = "scheduler.duration_s=900";  // the whole tour
#endif
  const auto one = omniflow::testing::run_graph_file(
      kGraph, {"scheduler.threads=1", "mission.report_png=''", duration});
  const auto two = omniflow::testing::run_graph_file(
      kGraph, {"scheduler.threads=2", "mission.report_png=''", duration});
  REQUIRE(one.error.empty());
  REQUIRE(two.error.empty());
  CHECK(one.scheduler->instants() == two.scheduler->instants());
  for (const auto& [channel, digest] : one.digests) {
    INFO(channel);
    CHECK(two.digests.at(channel) == digest);
  }
  CHECK(one.combined_digest == two.combined_digest);
}

TEST_CASE("a robot that strays from its plan asks for a new one, and the mission gets it") {
  // A 1 cm deviation limit is tighter than the tracking error after a turn, so re-plans happen.
  const auto outcome = omniflow::testing::run_graph_file(
      kGraph, {"controller.max_deviation_m=0.01", "scheduler.duration_s=40",
               "mission.report_png=''", "mission.max_replans=1000"});
  REQUIRE(outcome.error.empty());
  const auto& status = outcome.tracking.at("controller.status");
  const auto& paths = outcome.paths.at("planner.path");
  REQUIRE(status.back().replan_requests > 0);
  // Every request is answered by a plan under a new sequence number (the last one may still be
  // on its way when the run ends).
  CHECK(paths.size() >= status.back().replan_requests);
  CHECK(paths.size() <= status.back().replan_requests + 1);
  for (std::size_t k = 1; k < paths.size(); ++k) {
    CHECK(paths[k].header.sequence_number == paths[k - 1].header.sequence_number + 1);
    CHECK(paths[k].status == omniflow::PathStatus::kValid);
  }
  // After each request the robot stands still until the new plan arrives, then tracks again.
  bool tracking_after_replan = false;
  for (std::size_t k = 1; k < status.size(); ++k) {
    if (status[k - 1].state == omniflow::TrackingState::kReplanRequested &&
        status[k].state == omniflow::TrackingState::kTranslating) {
      tracking_after_replan = true;
      CHECK(status[k].path_sequence == status[k - 1].path_sequence + 1);
    }
  }
  CHECK(tracking_after_replan);
  CHECK(outcome.scalars.count("robot.collisions") == 0);
}

TEST_CASE("a run that ends mid-mission reports the goal under way, and the ones not attempted") {
  std::string out;
  CHECK(omniflow::testing::run_cli(
            "run -q " + kGraph.string() + " --duration 6 --set mission.report_png=\"''\"", out) ==
        0);
  CHECK_THAT(out, Catch::Contains("mission: 0 of 4 goals reached, 6.0 s of logical time"));
  CHECK_THAT(out, Catch::Contains("1. aisle 1 (10.00, 5.25): under way for"));
  CHECK_THAT(out, Catch::Contains("2. aisle 3 (19.00, 12.25): not attempted"));
}
