// Direct VO benchmark: the simulated warehouse (camera_sim's renderer and sensor effects, with
// seeded wheel odometry) on scripted tours with in-place rotations, across speeds, noise and
// exposure changes. Prints, per case: ATE RMSE (m and % of path) after SE(3) alignment with the
// wheel-derived scale and after Sim(3), the share of frames tracked, the scale error, the
// keyframes made, and the time per frame. Asserts nothing; exit code 1 when a case loses track
// or misses the goals, so a script can tell.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <sys/resource.h>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "omniflow/graph.hpp"
#include "omniflow/scheduler.hpp"
#include "omniflow/trajectory_eval.hpp"
#include "renderer.hpp"
#include "sensor_effects.hpp"
#include "visual_odometry.hpp"
#include "world.hpp"

namespace {

namespace fs = std::filesystem;
namespace vo = omniflow::direct_vo;
namespace sim = omniflow::camera_sim;
namespace ev = omniflow::evaluation;
using Clock = std::chrono::steady_clock;

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto index =
      static_cast<std::size_t>(std::ceil(p * static_cast<double>(values.size()))) - 1;
  return values[std::min(index, values.size() - 1)];
}

struct Tour {
  std::string name;
  std::vector<vo::GroundPose> waypoints;  ///< First: the start (theta: initial heading).
};

/// Tours through the free space of config/worlds/warehouse.yaml (its map: racks along x at
/// z = 3.5-4, 7-7.5, 10.5-11, 14-14.5 between x = 4-13 and 15-24).
std::vector<Tour> tours() {
  return {
      {"aisle loop",
       {{2.0, 1.5, M_PI / 2},
        {2.0, 5.25, 0},
        {12.0, 5.25, 0},
        {14.0, 5.25, 0},
        {14.0, 8.75, 0},
        {3.0, 8.75, 0}}},
      {"cross aisles",
       {{14.0, 2.5, M_PI / 2}, {14.0, 16.0, 0}, {25.0, 16.0, 0}, {26.0, 5.25, 0}, {16.0, 5.25, 0}}},
      {"staging",
       {{3.0, 17.0, 0},
        {27.0, 17.0, 0},
        {27.0, 12.25, 0},
        {16.0, 12.25, 0},
        {14.0, 12.25, 0},
        {14.0, 2.5, 0}}},
  };
}

/// The Fig. 4 motion: drive to each waypoint at v, turn in place at omega toward the next.
std::vector<vo::GroundPose> sample_tour(const Tour& tour, double speed_m_per_s,
                                        double omega_rad_per_s, double frame_rate_hz) {
  std::vector<vo::GroundPose> poses;
  vo::GroundPose pose = tour.waypoints.front();
  const double dt = 1.0 / frame_rate_hz;
  poses.push_back(pose);
  for (std::size_t i = 1; i < tour.waypoints.size(); ++i) {
    const auto& target = tour.waypoints[i];
    const double heading = std::atan2(target.z_m - pose.z_m, target.x_m - pose.x_m);
    double turn = std::remainder(heading - pose.theta_rad, 2 * M_PI);
    while (std::abs(turn) > 1e-9) {
      const double step = std::clamp(turn, -omega_rad_per_s * dt, omega_rad_per_s * dt);
      pose.theta_rad += step;
      turn -= step;
      poses.push_back(pose);
    }
    double remaining = std::hypot(target.x_m - pose.x_m, target.z_m - pose.z_m);
    while (remaining > 1e-9) {
      const double step = std::min(remaining, speed_m_per_s * dt);
      pose.x_m += step * std::cos(heading);
      pose.z_m += step * std::sin(heading);
      remaining -= step;
      poses.push_back(pose);
    }
  }
  return poses;
}

struct CaseSettings {
  double speed = 0.5, omega = 1.0, noise = 2.0, gain = 0.3, slip = 0.02;
  std::uint64_t seed = 1;
  int max_frames = 0;
  bool planar = true;
  bool floor = true;
  bool trace = false;              ///< Every frame's state on stderr.
  double photometric_noise = 0.0;  ///< VO's sigma_I, grey levels; 0: its default.
};

struct CaseResult {
  double path_m = 0, ate_se3_m = 0, ate_sim3_m = 0, scale_error = 0, tracked_share = 0;
  double p50_ms = 0, p99_ms = 0, max_ms = 0, final_scale = 0, final_scale_stddev = 0;
  int frames = 0, keyframes = 0, lost = 0;
  bool evaluated = false;
};

CaseResult run_case(const sim::World& world, const Tour& tour, const CaseSettings& c) {
  const sim::CameraModel camera;
  sim::Renderer renderer(world, camera);
  sim::SensorEffects effects(camera, {c.noise, c.gain, 7.0, 0.2, c.seed});
  const std::size_t pixels = static_cast<std::size_t>(camera.width_px) * camera.height_px;
  std::vector<float> radiance(pixels), depth(pixels);
  std::vector<std::uint8_t> image(pixels);
  vo::Settings settings;
  settings.camera_height_m = camera.height_m;
  settings.planar_motion = c.planar;
  settings.floor_scale = c.floor;
  if (c.photometric_noise > 0.0) settings.photometric_noise = c.photometric_noise;
  vo::DirectVisualOdometry odometry(settings, camera.width_px, camera.height_px,
                                    {camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px});
  const auto truth = sample_tour(tour, c.speed, c.omega, 60.0);
  // Wheel odometry: the true increments in the robot frame times (1 + slip), slip a seeded
  // first-order Gauss-Markov process (sigma = c.slip, 0.5 s), as robot_sim's wheels slip.
  std::mt19937_64 random(c.seed * 7919 + 13);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double decay = std::exp(-(1.0 / 60.0) / 0.5);
  double slip_t = 0, slip_r = 0;
  vo::GroundPose wheel = truth.front();
  std::vector<ev::StampedPose> estimate, ground_truth;
  std::vector<double> times_ms;
  CaseResult result;
  int last_keyframe = 0;
  const int frames = c.max_frames > 0 ? std::min<int>(c.max_frames, static_cast<int>(truth.size()))
                                      : static_cast<int>(truth.size());
  for (int n = 0; n < frames; ++n) {
    const auto& pose = truth[static_cast<std::size_t>(n)];
    if (n > 0) {
      const auto& previous = truth[static_cast<std::size_t>(n) - 1];
      slip_t = decay * slip_t + std::sqrt(1 - decay * decay) * c.slip * normal(random);
      slip_r = decay * slip_r + std::sqrt(1 - decay * decay) * c.slip * normal(random);
      const double dx = pose.x_m - previous.x_m, dz = pose.z_m - previous.z_m;
      const double c0 = std::cos(previous.theta_rad), s0 = std::sin(previous.theta_rad);
      const double forward = (dx * c0 + dz * s0) * (1 + slip_t);
      const double left = (-dx * s0 + dz * c0) * (1 + slip_t);
      const double turn =
          std::remainder(pose.theta_rad - previous.theta_rad, 2 * M_PI) * (1 + slip_r);
      const double wc = std::cos(wheel.theta_rad), ws = std::sin(wheel.theta_rad);
      wheel.x_m += forward * wc - left * ws;
      wheel.z_m += forward * ws + left * wc;
      wheel.theta_rad += turn;
    }
    const std::int64_t stamp_ns = static_cast<std::int64_t>(std::llround(n * 1e9 / 60.0));
    renderer.render(pose.x_m, pose.z_m, pose.theta_rad, radiance.data(), depth.data());
    effects.apply(radiance.data(), stamp_ns, static_cast<std::uint64_t>(n), image.data());
    const auto start = Clock::now();
    const vo::FrameResult r = odometry.process(image.data(), camera.width_px, &wheel);
    times_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    const vo::SE3 truth_camera = vo::camera_pose_in_world(pose, camera.height_m);
    ev::StampedPose gt;
    gt.time_s = stamp_ns * 1e-9;
    gt.position = truth_camera.translation;
    gt.orientation = Eigen::Quaterniond(truth_camera.rotation);
    ground_truth.push_back(gt);
    if (r.state == omniflow::VisualOdometryState::kLost) ++result.lost;
    if (r.pose_valid) {
      ev::StampedPose e;
      e.time_s = gt.time_s;
      e.position = r.world_from_camera.translation;
      e.orientation = Eigen::Quaterniond(r.world_from_camera.rotation);
      estimate.push_back(e);
    }
    if (c.trace) {
      fmt::print(
          stderr,
          "{:5d} state {} kf {:3d} scale {:.4f}+-{:.4f} est ({:.3f},{:.3f},{:.3f}) "
          "true ({:.3f},{:.3f},{:.3f}) wheel ({:.3f},{:.3f}) in {}/{} rms {:.2f} conv {} wa {}\n",
          n, static_cast<int>(r.state), r.keyframe_index, r.scale, r.scale_stddev, r.robot.x_m,
          r.robot.z_m, r.robot.theta_rad, pose.x_m, pose.z_m, pose.theta_rad, wheel.x_m, wheel.z_m,
          r.inliers, r.points, r.residual_rms, r.converged_points, r.wheel_assisted);
    }
    last_keyframe = static_cast<int>(r.keyframe_index);
    result.final_scale = r.scale;
    result.final_scale_stddev = r.scale_stddev;
  }
  result.frames = frames;
  result.keyframes = last_keyframe + 1;
  for (int n = 1; n < frames; ++n) {
    result.path_m += std::hypot(truth[n].x_m - truth[n - 1].x_m, truth[n].z_m - truth[n - 1].z_m);
  }
  result.tracked_share = static_cast<double>(estimate.size()) / frames;
  result.p50_ms = percentile(times_ms, 0.5);
  result.p99_ms = percentile(times_ms, 0.99);
  result.max_ms = percentile(times_ms, 1.0);
  if (estimate.size() >= 3) {
    const auto se3 = ev::evaluate_trajectory(estimate, ground_truth, ev::Alignment::kSE3, 0.001);
    const auto sim3 = ev::evaluate_trajectory(estimate, ground_truth, ev::Alignment::kSim3, 0.001);
    result.ate_se3_m = se3.ate_rmse_m;
    result.ate_sim3_m = sim3.ate_rmse_m;
    result.scale_error = 1.0 / sim3.scale - 1.0;  // estimate units per metre, minus one
    result.evaluated = true;
  }
  return result;
}

/// Collects what graphs/vo_sequence.yaml publishes: VO's camera poses and status, and the
/// sequence's ground truth.
class SequenceObserver final : public omniflow::MessageObserver {
 public:
  explicit SequenceObserver(const omniflow::ResolvedGraph& graph) {
    for (int c = 0; c < static_cast<int>(graph.channels.size()); ++c) {
      const std::string name = graph.channel_name(c);
      if (name == "vo.camera_pose") estimate_channel_ = c;
      if (name == "camera.ground_truth") truth_channel_ = c;
      if (name == "vo.status") status_channel_ = c;
    }
  }
  void on_publish(int channel, std::int64_t, const void* message) override {
    if (channel == estimate_channel_ || channel == truth_channel_) {
      const auto& pose = *static_cast<const omniflow::Pose3*>(message);
      ev::StampedPose p;
      p.time_s = static_cast<double>(pose.header.stamp_ns) * 1e-9;
      p.position = {pose.position_m[0], pose.position_m[1], pose.position_m[2]};
      p.orientation = Eigen::Quaterniond(pose.orientation_wxyz[0], pose.orientation_wxyz[1],
                                         pose.orientation_wxyz[2], pose.orientation_wxyz[3]);
      (channel == estimate_channel_ ? estimate : truth).push_back(p);
    } else if (channel == status_channel_) {
      statuses.push_back(*static_cast<const omniflow::VisualOdometryStatus*>(message));
    }
  }
  std::vector<ev::StampedPose> estimate, truth;
  std::vector<omniflow::VisualOdometryStatus> statuses;

 private:
  int estimate_channel_ = -1, truth_channel_ = -1, status_channel_ = -1;
};

struct Sequence {
  std::string name;
  std::vector<std::string> overrides;
};

/// Runs graphs/vo_sequence.yaml as a user would, on one shared sequence. Returns false when the
/// data is missing or the graph does not run.
bool run_sequence(const Sequence& sequence) {
  std::vector<std::string> overrides = sequence.overrides;
  omniflow::Diagnostics diagnostics;
  auto loaded = omniflow::load_graph(fs::path(OMNIFLOW_SOURCE_DIR) / "graphs/vo_sequence.yaml",
                                     overrides, diagnostics);
  if (!loaded.graph) {
    diagnostics.print(std::cerr);
    return false;
  }
  SequenceObserver observer(*loaded.graph);
  omniflow::Scheduler scheduler(std::move(*loaded.graph));
  scheduler.set_observer(&observer);
  if (!scheduler.configure().is_ok() || !scheduler.start().is_ok()) return false;
  scheduler.run();
  (void)scheduler.stop();
  const int vo = scheduler.graph().find_node("vo");
  const auto& stats = scheduler.statistics(vo);
  const std::size_t frames = observer.statuses.size();
  std::size_t lost = 0;
  for (const auto& st : observer.statuses)
    lost += st.state == omniflow::VisualOdometryState::kLost ? 1 : 0;
  const std::size_t tracked = observer.estimate.size();  // frames with a published pose
  const std::uint32_t keyframes =
      observer.statuses.empty() ? 0 : observer.statuses.back().keyframe_index + 1;
  std::string accuracy;
  if (!observer.truth.empty() && observer.estimate.size() >= 3) {
    double path = 0.0;
    for (std::size_t i = 1; i < observer.truth.size(); ++i)
      path += (observer.truth[i].position - observer.truth[i - 1].position).norm();
    try {
      const auto sim3 =
          ev::evaluate_trajectory(observer.estimate, observer.truth, ev::Alignment::kSim3, 0.02);
      const auto se3 =
          ev::evaluate_trajectory(observer.estimate, observer.truth, ev::Alignment::kSE3, 0.02);
      accuracy = fmt::format(
          "ATE sim3 {:.4f} m ({:.2f} % of {:.1f} m), ATE se3 {:.4f} m, sim3 scale {:.4f}",
          sim3.ate_rmse_m, 100.0 * sim3.ate_rmse_m / path, path, se3.ate_rmse_m, sim3.scale);
    } catch (const std::exception& e) {
      accuracy = e.what();
    }
  } else if (observer.truth.empty() && !observer.estimate.empty()) {
    // No ground truth (EuRoC's clip at rest): the drift is how far the estimate wanders.
    double drift = 0.0;
    for (const auto& p : observer.estimate)
      drift = std::max(drift, (p.position - observer.estimate.front().position).norm());
    accuracy = fmt::format("largest distance from the first pose {:.4f} (map units)", drift);
  } else {
    accuracy = "no pose published";
  }
  fmt::print(
      "{:<12} frames {:>4}  tracked {:.3f}  lost {:>3}  keyframes {:>3}  time/frame p50 {:.2f} "
      "p99 {:.2f} max {:.2f} ms\n             {}\n",
      sequence.name, frames, frames ? static_cast<double>(tracked) / frames : 0.0, lost, keyframes,
      stats.execution.percentile_ns(0.5) * 1e-6, stats.execution.percentile_ns(0.99) * 1e-6,
      stats.execution.max_ns() * 1e-6, accuracy);
  std::fflush(stdout);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Direct VO on the simulated warehouse: accuracy and time per frame"};
  CaseSettings base;
  std::string sweep = "default";
  int seeds = 1;
  app.add_option("--speed", base.speed, "Driving speed, m/s")->capture_default_str();
  app.add_option("--omega", base.omega, "Turning rate in place, rad/s")->capture_default_str();
  app.add_option("--noise", base.noise, "Pixel noise, grey levels")->capture_default_str();
  app.add_option("--gain", base.gain, "Exposure change amplitude A")->capture_default_str();
  app.add_option("--slip", base.slip, "Wheel slip standard deviation")->capture_default_str();
  app.add_option("--seeds", seeds, "Seeds per case")->capture_default_str();
  app.add_option("--frames", base.max_frames, "At most this many frames per tour (0: all)");
  app.add_option("--sweep", sweep, "default | speed | noise | gain | all")
      ->check(CLI::IsMember({"default", "speed", "noise", "gain", "all"}));
  std::string suite = "all";
  app.add_option("--suite", suite, "sim | sequences | all")
      ->check(CLI::IsMember({"sim", "sequences", "all"}));
  std::string motion = "planar";
  app.add_option("--motion", motion, "Tracking model on the simulated robot: planar | se3")
      ->check(CLI::IsMember({"planar", "se3"}));
  app.add_flag("--trace", base.trace, "Print every frame's state to stderr");
  app.add_option("--photometric-noise", base.photometric_noise,
                 "VO's sigma_I (eq. 2), grey levels; 0: its default")
      ->check(CLI::Range(0.0, 100.0));
  bool no_floor = false;
  app.add_flag("--no-floor", no_floor, "Scale from the wheels alone (no floor-plane measurement)");
  std::string data = std::string(OMNIFLOW_SOURCE_DIR) + "/../shared/data";
  app.add_option("--data", data, "The shared data folder (sequences)");
  CLI11_PARSE(app, argc, argv);
  base.planar = motion == "planar";
  base.floor = !no_floor;

  bool all_good = true;
  if (suite != "sim") {
    fmt::print(
        "Real sequences (graphs/vo_sequence.yaml, no wheels: monocular scale, SE(3) tracking)\n");
    const std::vector<Sequence> sequences = {
        {"TUM fr1_rpy", {}},
        {"KITTI 06",
         {"camera.path=" + data + "/kitti06_51_stereo",
          "camera.calibration=" + std::string(OMNIFLOW_SOURCE_DIR) + "/config/cameras/kitti06.yaml",
          "vo.floor_scale=true", "vo.camera_height_m=1.65"}},
        {"EuRoC V1_01",
         {"camera.path=" + data + "/euroc_v101_95",
          "camera.calibration=" + std::string(OMNIFLOW_SOURCE_DIR) +
              "/config/cameras/euroc_cam0.yaml"}},
    };
    for (const auto& sequence : sequences) {
      if (!fs::exists(data)) {
        fmt::print("{}: {} is missing\n", sequence.name, data);
        continue;
      }
      if (!run_sequence(sequence)) all_good = false;
    }
    if (suite == "sequences") return all_good ? 0 : 1;
    fmt::print("\n");
  }
  fmt::print("Simulated warehouse ({} tracking, wheel odometry with {} % slip)\n", motion,
             100.0 * base.slip);

  const sim::World world =
      sim::load_world(fs::path(OMNIFLOW_SOURCE_DIR) / "config/worlds/warehouse.yaml");
  std::vector<std::pair<std::string, CaseSettings>> cases;
  cases.emplace_back("default", base);
  auto add = [&](const std::string& what, auto&& modify, const std::vector<double>& values) {
    for (double v : values) {
      CaseSettings c = base;
      modify(c, v);
      cases.emplace_back(fmt::format("{}={}", what, v), c);
    }
  };
  if (sweep == "speed" || sweep == "all") {
    add("speed", [](CaseSettings& c, double v) { c.speed = v; }, {0.25, 1.0});
    add("omega", [](CaseSettings& c, double v) { c.omega = v; }, {0.5, 2.0});
  }
  if (sweep == "noise" || sweep == "all")
    add("noise", [](CaseSettings& c, double v) { c.noise = v; }, {0.0, 5.0, 10.0});
  if (sweep == "gain" || sweep == "all")
    add("gain", [](CaseSettings& c, double v) { c.gain = v; }, {0.0, 0.6});

  fmt::print(
      "{:<14} {:<14} {:>4} {:>7} {:>6} {:>9} {:>7} {:>9} {:>7} {:>7} {:>5} {:>5} {:>6} "
      "{:>6} {:>6}\n",
      "case", "tour", "seed", "path_m", "frames", "ATE_se3_m", "%path", "ATE_sim3", "scale%",
      "tracked", "lost", "KFs", "p50ms", "p99ms", "maxms");

  for (const auto& [label, settings] : cases) {
    for (const Tour& tour : tours()) {
      for (int s = 0; s < seeds; ++s) {
        CaseSettings c = settings;
        c.seed = settings.seed + static_cast<std::uint64_t>(s);
        const CaseResult r = run_case(world, tour, c);
        const double percent = r.path_m > 0 ? 100.0 * r.ate_se3_m / r.path_m : 0.0;
        fmt::print(
            "{:<14} {:<14} {:>4} {:>7.1f} {:>6} {:>9.4f} {:>7.3f} {:>9.4f} {:>7.2f} "
            "{:>7.3f} {:>5} {:>5} {:>6.2f} {:>6.2f} {:>6.2f}\n",
            label, tour.name, c.seed, r.path_m, r.frames, r.ate_se3_m, percent, r.ate_sim3_m,
            100.0 * r.scale_error, r.tracked_share, r.lost, r.keyframes, r.p50_ms, r.p99_ms,
            r.max_ms);
        std::fflush(stdout);
        if (!r.evaluated || percent > 1.0 || std::abs(r.scale_error) > 0.02 || r.lost > 0)
          all_good = false;
      }
    }
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  fmt::print("peak resident memory: {:.0f} MB\n", usage.ru_maxrss / 1024.0);
  fmt::print("goals (ATE < 1 % of path, |scale error| < 2 %, no loss): {}\n",
             all_good ? "met" : "NOT met");
  return all_good ? 0 : 1;
}
