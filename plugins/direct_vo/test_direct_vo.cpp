// direct_vo: synthetic cases with exact answers, rendered by camera_sim's renderer.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <set>
#include <sstream>
#include <vector>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/trajectory_eval.hpp"
#include "renderer.hpp"
#include "sensor_effects.hpp"
#include "visual_odometry.hpp"
#include "world.hpp"

namespace {

namespace vo = omniflow::direct_vo;
namespace sim = omniflow::camera_sim;
const std::filesystem::path kWorld =
    std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "config/worlds/warehouse.yaml";

const sim::World& warehouse() {
  static const sim::World world = sim::load_world(kWorld);
  return world;
}

/// Renders the warehouse's camera view from a robot pose, with camera_sim's sensor effects.
class Camera final {
 public:
  explicit Camera(double noise = 2.0, std::uint64_t seed = 1)
      : renderer_(warehouse(), model()),
        effects_(model(), {noise, 0.0, 10.0, 0.2, seed}),
        radiance_(640 * 480),
        depth_(640 * 480),
        image_(640 * 480) {}
  static sim::CameraModel model() { return {}; }
  static vo::Intrinsics intrinsics() { return {320.0, 320.0, 319.5, 239.5}; }
  const std::vector<std::uint8_t>& render(const vo::GroundPose& pose, double gain = 1.0) {
    renderer_.render(pose.x_m, pose.z_m, pose.theta_rad, radiance_.data(), depth_.data());
    for (float& r : radiance_)
      r *= static_cast<float>(gain);
    effects_.apply(radiance_.data(), frame_ * 16'666'667, frame_, image_.data());
    ++frame_;
    return image_;
  }
  const std::vector<float>& depth() const { return depth_; }

 private:
  sim::Renderer renderer_;
  sim::SensorEffects effects_;
  std::vector<float> radiance_, depth_;
  std::vector<std::uint8_t> image_;
  std::uint64_t frame_ = 0;
};

vo::Settings settings() {
  return vo::Settings{};
}

}  // namespace

TEST_CASE("a known motion between two rendered frames is recovered") {
  Camera camera;
  const vo::GroundPose start{3.0, 2.5, 0.3};
  const vo::GroundPose moved{3.12, 2.55, 0.36};
  vo::Settings s = settings();
  s.planar_motion = GENERATE(false, true);
  INFO("planar motion: " << s.planar_motion);
  vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
  (void)odometry.process(camera.render(start).data(), 640, nullptr, start);
  odometry.set_keyframe_depths(camera.depth().data(), 0.01);
  const vo::FrameResult result = odometry.process(camera.render(moved).data(), 640, nullptr, start);
  REQUIRE(result.pose_valid);
  INFO(fmt::format("estimated ({}, {}, {}), inliers {}/{}, rms {}", result.robot.x_m,
                   result.robot.z_m, result.robot.theta_rad, result.inliers, result.points,
                   result.residual_rms));
  CHECK(std::abs(result.robot.x_m - moved.x_m) < 0.005);
  CHECK(std::abs(result.robot.z_m - moved.z_m) < 0.005);
  CHECK(std::abs(result.robot.theta_rad - moved.theta_rad) < 0.002);
}

TEST_CASE("SE(3) exp: a rotation about y by a known angle, and a screw motion") {
  vo::Vector6d delta = vo::Vector6d::Zero();
  delta(4) = 0.3;  // omega about y
  const vo::SE3 r = vo::SE3::exp(delta);
  CHECK(r.rotation(0, 0) == Approx(std::cos(0.3)));
  CHECK(r.rotation(0, 2) == Approx(std::sin(0.3)));
  CHECK(r.translation.norm() == Approx(0.0).margin(1e-15));
  delta << 1.0, 0.0, 0.0, 0.0, 0.0, M_PI;  // half a turn about z while moving along x
  const vo::SE3 screw = vo::SE3::exp(delta);
  // V = I + (1 - cos t)/t^2 [w]x + (t - sin t)/t^3 [w]x^2 applied to (1, 0, 0): (0, 2/pi, 0).
  CHECK(screw.translation.x() == Approx(0.0).margin(1e-12));
  CHECK(screw.translation.y() == Approx(2.0 / M_PI));
  CHECK((screw * screw.inverse()).translation.norm() == Approx(0.0).margin(1e-12));
}

TEST_CASE("eq. 3 fuses two inverse depths as the paper writes it") {
  // Hand-computed: prior N(0.5, 0.04), observation N(0.3, 0.01):
  // mean = (0.04 * 0.3 + 0.01 * 0.5) / 0.05 = 0.34, variance = 0.04 * 0.01 / 0.05 = 0.008.
  const vo::InverseDepth fused = vo::fuse({0.5, 0.04}, {0.3, 0.01});
  CHECK(fused.mean == Approx(0.34));
  CHECK(fused.variance == Approx(0.008));
  // Symmetric, and an uninformative prior leaves the observation.
  const vo::InverseDepth swapped = vo::fuse({0.3, 0.01}, {0.5, 0.04});
  CHECK(swapped.mean == Approx(fused.mean));
  const vo::InverseDepth vague = vo::fuse({1.0, 1e12}, {0.25, 0.01});
  CHECK(vague.mean == Approx(0.25));
  CHECK(vague.variance == Approx(0.01));
}

TEST_CASE("depths converge to the rendered ones on a wheel-odometry baseline, noisy or not") {
  struct Result {
    std::size_t converged;
    double q10, q50, q90, measured_noise;
  };
  const auto run = [](double camera_noise, bool adapt_to_noise) {
    Camera camera(camera_noise);
    vo::GroundPose pose{14.0, 4.5, M_PI / 2};  // looking up the cross aisle
    vo::Settings s = settings();
    s.init_converged_share = 1.0;  // stay in initialisation: the poses come from the odometry
    s.adapt_to_noise = adapt_to_noise;
    vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
    (void)odometry.process(camera.render(pose).data(), 640, &pose);
    const std::vector<float> true_depth = camera.depth();
    for (int i = 1; i <= 48; ++i) {
      pose.z_m += 0.5 / 60;
      const vo::FrameResult r = odometry.process(camera.render(pose).data(), 640, &pose);
      REQUIRE(r.state == omniflow::VisualOdometryState::kInitializing);
      REQUIRE_FALSE(r.pose_valid);
    }
    std::vector<double> ratios;
    for (const auto& point : odometry.keyframe_points()) {
      if (!point.converged) continue;
      const float depth =
          true_depth[static_cast<std::size_t>(point.v) * 640 + static_cast<std::size_t>(point.u)];
      ratios.push_back(1.0 / point.inverse_depth / depth);
    }
    REQUIRE(ratios.size() > 600);
    std::sort(ratios.begin(), ratios.end());
    const auto quantile = [&](double q) {
      return ratios[static_cast<std::size_t>(q * static_cast<double>(ratios.size() - 1))];
    };
    return Result{ratios.size(), quantile(0.1), quantile(0.5), quantile(0.9),
                  odometry.image_noise()};
  };
  for (const double noise : {0.0, 2.0, 5.0, 10.0}) {
    const Result r = run(noise, true);
    INFO(
        fmt::format("camera noise {}: measured {:.2f}; {} converged; depth ratio quantiles "
                    "10/50/90 %: {:.3f} {:.4f} {:.3f}",
                    noise, r.measured_noise, r.converged, r.q10, r.q50, r.q90));
    // Immerkaer's estimate, with the median, on the rendered aisle and 8-bit quantisation.
    CHECK(r.measured_noise < 0.5 + 1.25 * noise);
    CHECK(r.measured_noise > 0.75 * noise);
    CHECK(std::abs(r.q50 - 1.0) < 0.01);  // metric, unbiased
    CHECK(r.q10 > (noise <= 2.0 ? 0.85 : 0.4));
    CHECK(r.q90 < 1.15);
  }
  // Without the adaptation, noise peaks pass T_g and their random matches bias the depths near.
  const Result fixed = run(10.0, false);
  INFO(fmt::format("noise 10, T_g and sigma_I fixed: median depth ratio {:.3f}", fixed.q50));
  CHECK(fixed.q50 < 0.9);
}

TEST_CASE("a depth certain and wrong is found out and starts again") {
  // One pixel block in ten gets depths 0.4 times the true ones, certain to 1 %: the epipolar
  // search around them finds no match, and the points must start again rather than keep their
  // false certainty (which would map obstacles that are not there).
  const auto corrupted = [](int u, int v) { return (u / 16 + v / 16) % 10 == 0; };
  const auto run = [&](int max_disagreements, std::uint64_t& resets) {
    Camera camera;
    vo::GroundPose pose{14.0, 4.5, M_PI / 2};  // looking up the cross aisle
    vo::Settings s = settings();
    s.max_depth_disagreements = max_disagreements;
    s.keyframe_distance_m = 10.0;  // one keyframe throughout
    s.keyframe_parallax_px = 1000.0;
    s.keyframe_min_visible_share = 0.0;
    vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
    (void)odometry.process(camera.render(pose).data(), 640, &pose);
    const std::vector<float> true_depth = camera.depth();
    std::vector<float> wrong = true_depth;
    for (std::size_t i = 0; i < wrong.size(); ++i)
      if (corrupted(static_cast<int>(i % 640), static_cast<int>(i / 640))) wrong[i] *= 0.4F;
    odometry.set_keyframe_depths(wrong.data(), 0.01);
    for (int i = 1; i <= 48; ++i) {
      pose.z_m += 0.5 / 60;
      (void)odometry.process(camera.render(pose).data(), 640, &pose);
    }
    resets = odometry.depth_resets();
    int still_wrong = 0, converged = 0;
    for (const auto& point : odometry.keyframe_points()) {
      if (!point.visible) continue;  // out of view at the end: searched for a while only
      if (!corrupted(static_cast<int>(point.u), static_cast<int>(point.v))) continue;
      if (!point.converged) continue;
      const float depth =
          true_depth[static_cast<std::size_t>(point.v) * 640 + static_cast<std::size_t>(point.u)];
      ++converged;
      if (1.0 / point.inverse_depth < 0.6 * depth) ++still_wrong;
    }
    return converged > 0 ? static_cast<double>(still_wrong) / converged : 1.0;
  };
  std::uint64_t resets = 0, resets_off = 0;
  const double share_wrong = run(3, resets);
  const double share_wrong_off = run(255, resets_off);
  INFO(fmt::format("still wrong: {:.3f} with restarts ({} of them), {:.3f} without", share_wrong,
                   resets, share_wrong_off));
  CHECK(resets > 50);
  // Half are found out. The rest lie on smooth texture where a wrong depth still finds a match
  // within its own +-2 sigma (the ceiling 14 m away, 0.4 m of baseline), or restarted and
  // locked onto another wrong match. A wider search about converged points finds more of
  // them but restarts good points too: the tours' ATE grew from 0.1-0.4 % to 0.8-3.3 %.
  CHECK(share_wrong < 0.6);
  CHECK(share_wrong_off > 0.9);  // the check can fail: without restarts they all stay wrong
}

TEST_CASE("a pure rotation is tracked and triangulates nothing") {
  Camera camera;
  const vo::GroundPose start{5.0, 5.25, 0.0};
  vo::DirectVisualOdometry odometry(settings(), 640, 480, Camera::intrinsics());
  (void)odometry.process(camera.render(start).data(), 640, nullptr, start);
  odometry.set_keyframe_depths(camera.depth().data(), 0.05);
  std::vector<float> before;
  for (const auto& p : odometry.keyframe_points())
    before.push_back(p.inverse_depth);
  vo::GroundPose turned = start;
  for (int i = 1; i <= 10; ++i) {
    turned.theta_rad += 0.01;  // 0.6 rad/s at 60 Hz
    const vo::FrameResult r = odometry.process(camera.render(turned).data(), 640, nullptr, start);
    REQUIRE(r.pose_valid);
    CHECK(odometry.depth_updates_last_frame() == 0);
    CHECK(std::abs(r.robot.theta_rad - turned.theta_rad) < 0.002);
    CHECK(std::hypot(r.robot.x_m - start.x_m, r.robot.z_m - start.z_m) < 0.01);
  }
  REQUIRE(odometry.keyframe_points().size() == before.size());
  for (std::size_t i = 0; i < before.size(); ++i)
    REQUIRE(odometry.keyframe_points()[i].inverse_depth == before[i]);
}

TEST_CASE("two views give the motion's direction, and a rotation in place is refused") {
  // The loading bay: the pallet's books 2-3.5 m ahead, the brick wall behind, the floor. (In an
  // aisle ORB finds few corners that are not repeated beams: see the README.)
  Camera camera;
  const vo::GroundPose start{24.0, 4.0, 0.0};
  vo::TwoViewInitializer two_view(Camera::intrinsics(), 640, 480, 2000);
  two_view.set_reference(camera.render(start).data(), 640);
  const vo::TwoViewLimits limits;
  struct Case {
    double dx, dz, dtheta;
  };
  for (const Case c : {Case{0.3, 0.0, 0.0}, Case{0.0, -0.25, -0.03}, Case{0.2, 0.2, 0.02}}) {
    const vo::GroundPose moved{start.x_m + c.dx, start.z_m + c.dz, start.theta_rad + c.dtheta};
    const auto motion = two_view.estimate(camera.render(moved).data(), 640, limits);
    INFO("moved by " << c.dx << ", " << c.dz << " m, " << c.dtheta << " rad");
    INFO("refused: " << (motion.refused ? motion.refused : "no"));
    REQUIRE(motion.refused == nullptr);
    const vo::SE3 truth =
        vo::camera_pose_in_world(moved, 0.3).inverse() * vo::camera_pose_in_world(start, 0.3);
    const double direction_error = std::acos(std::clamp(
        motion.second_from_first.translation.dot(truth.translation.normalized()), -1.0, 1.0));
    const double rotation_error = (motion.second_from_first * truth.inverse()).angle();
    INFO("direction off by " << direction_error << " rad, rotation by " << rotation_error);
    // ORB's corners and a 1 px RANSAC threshold: a few degrees (the VO refines it directly).
    CHECK(direction_error < 0.06);
    CHECK(rotation_error < 0.01);
    CHECK(motion.inliers >= limits.min_inliers);
    CHECK(motion.homography_share < limits.max_homography_share);
    // The median feature: on the pallet 2-3.5 m ahead or the wall 5.8 m ahead.
    const double median_depth_m = std::hypot(c.dx, c.dz) / motion.median_inverse_depth;
    CHECK(median_depth_m > 2.0);
    CHECK(median_depth_m < 6.0);
  }
  for (const double turn : {0.05, -0.1}) {
    INFO("turned in place by " << turn << " rad");
    const vo::GroundPose turned{start.x_m, start.z_m, start.theta_rad + turn};
    const auto motion = two_view.estimate(camera.render(turned).data(), 640, limits);
    INFO("inliers " << motion.inliers << ", homography share " << motion.homography_share
                    << ", parallax " << motion.median_parallax_rad);
    CHECK(motion.refused != nullptr);
  }
}

TEST_CASE("without wheels, two views initialise a start too fast for the paper's mu = 1") {
  // Toward the loading bay's pallet: 0.2 m a frame to begin with (a 10 Hz camera at 2 m/s, as
  // on KITTI), then 5 cm a frame.
  const vo::GroundPose start{22.0, 4.2, 0.0};
  auto travelled = [](int frame) { return frame <= 2 ? 0.2 * frame : 0.4 + 0.05 * (frame - 2); };
  struct Run {
    std::vector<vo::FrameResult> results;
    std::uint64_t two_views = 0;
  };
  auto run = [&](bool two_view_initialisation) {
    Camera camera;
    vo::Settings s = settings();
    s.two_view_initialisation = two_view_initialisation;
    s.floor_scale = false;  // the map's unit is the two views' baseline
    vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
    Run r;
    for (int i = 0; i < 20; ++i) {
      const vo::GroundPose pose{start.x_m + travelled(i), start.z_m, start.theta_rad};
      r.results.push_back(odometry.process(camera.render(pose).data(), 640, nullptr, start));
    }
    r.two_views = odometry.two_view_initialisations();
    return r;
  };
  // The scale is the map's own: fitted, then the worst heading error and the worst position
  // error as a share of the distance travelled.
  struct Errors {
    int poses = 0;
    double heading_rad = 0.0, position_share = 0.0;
  };
  auto errors = [&](const Run& r) {
    Errors e;
    double along_dot = 0.0, travelled_squared = 0.0;
    for (int i = 0; i < static_cast<int>(r.results.size()); ++i) {
      const vo::FrameResult& f = r.results[static_cast<std::size_t>(i)];
      if (!f.pose_valid) continue;
      ++e.poses;
      along_dot += (f.robot.x_m - start.x_m) * travelled(i);
      travelled_squared += travelled(i) * travelled(i);
    }
    if (e.poses < 2 || !(along_dot > 0.0)) {
      e.position_share = std::numeric_limits<double>::infinity();
      return e;
    }
    const double scale = along_dot / travelled_squared;
    const double total = scale * travelled(static_cast<int>(r.results.size()) - 1);
    for (int i = 0; i < static_cast<int>(r.results.size()); ++i) {
      const vo::FrameResult& f = r.results[static_cast<std::size_t>(i)];
      if (!f.pose_valid) continue;
      e.heading_rad = std::max(e.heading_rad, std::abs(f.robot.theta_rad - start.theta_rad));
      const double error =
          std::hypot(f.robot.x_m - start.x_m - scale * travelled(i), f.robot.z_m - start.z_m);
      e.position_share = std::max(e.position_share, error / total);
    }
    return e;
  };
  const Run paper = run(false), two_view = run(true);
  const Errors paper_errors = errors(paper), two_view_errors = errors(two_view);
  INFO("paper's start: " << paper_errors.poses << " poses, heading off by up to "
                         << paper_errors.heading_rad << " rad, position by up to "
                         << 100 * paper_errors.position_share << " % of the path");
  INFO("two views: " << two_view_errors.poses << " poses, heading off by up to "
                     << two_view_errors.heading_rad << " rad, position by up to "
                     << 100 * two_view_errors.position_share << " % of the path");
  CHECK(paper.two_views == 0);
  CHECK(two_view.two_views == 1);
  CHECK(two_view_errors.poses >= 15);
  CHECK(two_view_errors.heading_rad < 0.01);
  CHECK(two_view_errors.position_share < 0.05);
  // What the paper's start does with the same images: a turn where there is none.
  CHECK(paper_errors.heading_rad > 5 * two_view_errors.heading_rad);
}

TEST_CASE("a frame with its exposure doubled still tracks") {
  Camera camera;
  const vo::GroundPose start{6.0, 8.75, 0.0};
  const vo::GroundPose moved{6.05, 8.75, 0.01};
  vo::DirectVisualOdometry odometry(settings(), 640, 480, Camera::intrinsics());
  (void)odometry.process(camera.render(start, 0.6).data(), 640, nullptr, start);
  odometry.set_keyframe_depths(camera.depth().data(), 0.02);
  const vo::FrameResult r = odometry.process(camera.render(moved, 1.2).data(), 640, nullptr, start);
  REQUIRE(r.pose_valid);
  CHECK(std::abs(r.robot.x_m - moved.x_m) < 0.01);
  CHECK(std::abs(r.robot.theta_rad - moved.theta_rad) < 0.003);
}

TEST_CASE("black and constant frames give no pose") {
  Camera camera;
  const vo::GroundPose start{6.0, 8.75, 0.0};
  const std::vector<std::uint8_t> black(640 * 480, 0), grey(640 * 480, 128);
  SECTION("as the first frame: waiting, nothing to track") {
    vo::DirectVisualOdometry odometry(settings(), 640, 480, Camera::intrinsics());
    for (const auto* frame : {&black, &grey}) {
      const vo::FrameResult r = odometry.process(frame->data(), 640, nullptr, start);
      CHECK(r.state == omniflow::VisualOdometryState::kWaitingForImage);
      CHECK_FALSE(r.pose_valid);
    }
    // A real frame afterwards starts it.
    CHECK(odometry.process(camera.render(start).data(), 640, nullptr, start).state ==
          omniflow::VisualOdometryState::kInitializing);
  }
  SECTION("while tracking: lost, counted, then found again") {
    vo::DirectVisualOdometry odometry(settings(), 640, 480, Camera::intrinsics());
    (void)odometry.process(camera.render(start).data(), 640, nullptr, start);
    odometry.set_keyframe_depths(camera.depth().data(), 0.02);
    REQUIRE(odometry.process(camera.render(start).data(), 640, nullptr, start).pose_valid);
    for (const auto* frame : {&black, &grey}) {
      const vo::FrameResult r = odometry.process(frame->data(), 640, nullptr, start);
      CHECK(r.state == omniflow::VisualOdometryState::kLost);
      CHECK_FALSE(r.pose_valid);
    }
    const vo::FrameResult back = odometry.process(camera.render(start).data(), 640, nullptr, start);
    CHECK(back.pose_valid);
    CHECK(back.lost_frames == 2);
    CHECK(std::hypot(back.robot.x_m - start.x_m, back.robot.z_m - start.z_m) < 0.01);
  }
}

TEST_CASE("a sequence that loses track reports it and reinitialises") {
  Camera camera;
  vo::Settings s = settings();
  s.max_lost_frames = 3;
  vo::GroundPose pose{3.0, 5.25, 0.0};
  vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
  std::uint64_t noise_state = 12345;
  std::vector<std::uint8_t> noise(640 * 480);
  int lost = 0, initializing_after_loss = 0;
  for (int i = 0; i < 150; ++i) {
    pose.x_m += 0.5 / 60;
    const bool covered = i >= 50 && i < 56;  // a hand over the lens: random noise
    const std::uint8_t* frame;
    if (covered) {
      for (auto& p : noise) {
        noise_state = noise_state * 6364136223846793005ULL + 1442695040888963407ULL;
        p = static_cast<std::uint8_t>(noise_state >> 56);
      }
      frame = noise.data();
    } else {
      frame = camera.render(pose).data();
    }
    const vo::FrameResult r = odometry.process(frame, 640, &pose);
    if (covered) {
      CHECK_FALSE(r.pose_valid);
      lost += r.state == omniflow::VisualOdometryState::kLost ? 1 : 0;
      initializing_after_loss += r.state == omniflow::VisualOdometryState::kInitializing ? 1 : 0;
    }
    if (i == 149) {
      CHECK(r.lost_frames >= 4);
      // Reinitialised on the wheels: tracking again, where the robot is.
      CHECK(r.pose_valid);
      CHECK(std::hypot(r.robot.x_m - pose.x_m, r.robot.z_m - pose.z_m) < 0.05);
    }
  }
  CHECK(lost >= 4);
  CHECK(initializing_after_loss >= 1);
}

TEST_CASE("metric scale from the wheels: a straight drive comes out in metres") {
  Camera camera;
  vo::Settings s = settings();
  s.planar_motion = true;
  s.floor_scale = GENERATE(false, true);
  INFO("floor scale: " << s.floor_scale);
  vo::GroundPose pose{3.0, 5.25, 0.0};
  const vo::GroundPose start = pose;
  vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
  vo::FrameResult last;
  int keyframes = 0;
  for (int i = 0; i < 300; ++i) {  // 2.5 m at 0.5 m/s
    pose.x_m = start.x_m + 0.5 * i / 60.0;
    // Wheels that read 3 % long: the scale must come out of the images and the floor
    // (floor on) or carry the wheels' bias (floor off), never be the VO's arbitrary unit.
    vo::GroundPose wheel = pose;
    wheel.x_m = start.x_m + 1.03 * (pose.x_m - start.x_m);
    last = odometry.process(camera.render(pose).data(), 640, &wheel);
    keyframes += last.keyframe_finished ? 1 : 0;
  }
  REQUIRE(last.pose_valid);
  CHECK(keyframes >= 4);
  const double travelled = last.robot.x_m - start.x_m;
  INFO("travelled " << travelled << " m of 2.49 m; scale " << last.scale << " +- "
                    << last.scale_stddev);
  CHECK(std::abs(travelled - (pose.x_m - start.x_m)) < 0.06 * 2.49);
  CHECK(last.scale_stddev > 0.0);
  CHECK(last.scale_stddev < 0.05);
}

TEST_CASE("toward a wall on depths still at their prior: tracked with the centre from the wheels") {
  // As after a turn in place (seed 4 of the vision tour, t = 487.6 s): a keyframe whose depths
  // are all priors, off by a factor, and the robot drives straight at the wall 2.9 m ahead. The
  // wheels give the optical centre; a point then fits only within its depth's uncertainty. With
  // the depths 3 times too far, the plain outlier test's share (under 0.5 from the 10th frame,
  // 800 of 1985 points) lost frames until they converged, as it lost 13 in closed loop.
  Camera camera(2.2);
  vo::Settings s = settings();
  s.planar_motion = true;
  vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
  vo::GroundPose pose{2.86, 11.5, -M_PI};
  (void)odometry.process(camera.render(pose).data(), 640, &pose);
  const double factor = GENERATE(0.4, 3.0);
  INFO("depths " << factor << " times the true ones");
  odometry.set_keyframe_depths(camera.depth().data(), 0.6, /*converged=*/false, factor);
  std::uint32_t lost = 0;
  int assisted = 0;
  double worst_error_m = 0.0, worst_heading_rad = 0.0;
  for (int i = 1; i <= 30; ++i) {  // 0.15 m at 0.3 m/s
    pose.x_m -= 0.3 / 60.0;
    const vo::FrameResult r = odometry.process(camera.render(pose).data(), 640, &pose);
    lost = r.lost_frames;
    if (!r.pose_valid) continue;
    assisted += r.wheel_assisted ? 1 : 0;
    worst_error_m =
        std::max(worst_error_m, std::hypot(r.robot.x_m - pose.x_m, r.robot.z_m - pose.z_m));
    worst_heading_rad = std::max(
        worst_heading_rad, std::abs(std::remainder(r.robot.theta_rad - pose.theta_rad, 2 * M_PI)));
  }
  INFO("lost " << lost << " frames; " << assisted << " with the centre from the wheels; worst "
               << worst_error_m << " m and " << worst_heading_rad << " rad off");
  CHECK(lost == 0);
  CHECK(assisted > 0);
  CHECK(worst_error_m < 0.02);
  CHECK(worst_heading_rad < 0.01);
}

TEST_CASE("a map-matching offset moves the next keyframe, by the gain and at most the cap") {
  vo::Settings s = settings();
  s.planar_motion = true;
  s.map_correction_gain = 0.5;
  s.max_map_correction_m = GENERATE(0.2, 0.03);
  INFO("cap " << s.max_map_correction_m << " m");
  // Two runs on the same images: one is offered (0.1, -0.05) m on its second keyframe, then a
  // stale offset measured on its first; the other nothing.
  Camera camera_a, camera_b;
  vo::DirectVisualOdometry corrected(s, 640, 480, Camera::intrinsics());
  vo::DirectVisualOdometry plain(s, 640, 480, Camera::intrinsics());
  vo::GroundPose pose{3.0, 5.25, 0.0};
  const double start_x = pose.x_m;
  Eigen::Vector2d applied = Eigen::Vector2d::Zero();
  int corrections = 0;
  bool offered = false, stale_offered = false;
  vo::FrameResult a, b;
  for (int i = 0; i < 240; ++i) {  // 2 m at 0.5 m/s
    pose.x_m = start_x + 0.5 * i / 60.0;
    a = corrected.process(camera_a.render(pose).data(), 640, &pose);
    b = plain.process(camera_b.render(pose).data(), 640, &pose);
    if (a.keyframe_finished) {
      applied += a.position_correction_m;
      corrections += a.position_correction_m.isZero() ? 0 : 1;
    }
    if (!offered && a.keyframe_index == 1) {
      corrected.offer_position_correction(1, 0.1, -0.05);
      offered = true;
    } else if (offered && corrections == 1 && !stale_offered) {
      // Measured on keyframe 1, whose points did not have the correction just applied.
      corrected.offer_position_correction(1, 0.1, -0.05);
      stale_offered = true;
    }
  }
  REQUIRE(a.pose_valid);
  REQUIRE(b.pose_valid);
  CHECK(corrections == 1);
  CHECK(corrected.position_corrections() == 1);
  const Eigen::Vector2d expected = Eigen::Vector2d(0.05, -0.025) *
                                   std::min(1.0, s.max_map_correction_m / std::hypot(0.05, 0.025));
  CHECK(applied.x() == Approx(expected.x()).margin(1e-12));
  CHECK(applied.y() == Approx(expected.y()).margin(1e-12));
  CHECK(corrected.position_correction_sum_m() == Approx(expected.norm()));
  // The whole trajectory after it moved by the offset: the run goes on from the shifted keyframe.
  CHECK(a.robot.x_m - b.robot.x_m == Approx(expected.x()).margin(0.01));
  CHECK(a.robot.z_m - b.robot.z_m == Approx(expected.y()).margin(0.01));
}

namespace {
std::vector<omniflow::evaluation::StampedPose> to_trajectory(
    const std::vector<omniflow::Pose3>& poses) {
  std::vector<omniflow::evaluation::StampedPose> out;
  for (const auto& pose : poses) {
    omniflow::evaluation::StampedPose p;
    p.time_s = static_cast<double>(pose.header.stamp_ns) * 1e-9;
    p.position = {pose.position_m[0], pose.position_m[1], pose.position_m[2]};
    p.orientation = Eigen::Quaterniond(pose.orientation_wxyz[0], pose.orientation_wxyz[1],
                                       pose.orientation_wxyz[2], pose.orientation_wxyz[3]);
    out.push_back(p);
  }
  return out;
}
}  // namespace

TEST_CASE("the declared ranges' edges track a straight drive and a turn") {
  // pyramid_levels 1..6, point_count 100..20000, block_px 4..512: each edge of the node's declared
  // range must still give a VO that initialises, tracks and stays metric, not only run.
  struct Edge {
    const char* name;
    int pyramid_levels, point_count, block_px, min_inliers;
  };
  // point_count 100 needs min_inliers at most a third of it (the node refuses more, see below).
  const Edge edge =
      GENERATE(Edge{"pyramid_levels 1", 1, 2000, 32, 60}, Edge{"pyramid_levels 6", 6, 2000, 32, 60},
               Edge{"point_count 100", 4, 100, 32, 33}, Edge{"point_count 20000", 4, 20000, 32, 60},
               Edge{"block_px 4", 4, 2000, 4, 60}, Edge{"block_px 512", 4, 2000, 512, 60});
  INFO(edge.name);
  Camera camera;
  vo::Settings s = settings();
  s.planar_motion = true;
  s.pyramid_levels = edge.pyramid_levels;
  s.point_count = edge.point_count;
  s.block_px = edge.block_px;
  s.min_inliers = edge.min_inliers;
  vo::GroundPose pose{3.0, 5.25, 0.0};
  const vo::GroundPose start = pose;
  vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
  vo::FrameResult last;
  int lost = 0, with_pose = 0;
  for (int i = 0; i < 240; ++i) {  // 1.5 m at 0.5 m/s, then a quarter turn in place at 1 rad/s
    if (i < 180) {
      pose.x_m = start.x_m + 0.5 * i / 60.0;
    } else {
      pose.theta_rad = (i - 179) / 60.0;
    }
    last = odometry.process(camera.render(pose).data(), 640, &pose);
    lost += last.state == omniflow::VisualOdometryState::kLost ? 1 : 0;
    with_pose += last.pose_valid ? 1 : 0;
  }
  INFO(
      fmt::format("{} frames with a pose, {} lost; end ({:.3f}, {:.3f}, {:.3f}) against ({:.3f}, "
                  "{:.3f}, {:.3f})",
                  with_pose, lost, last.robot.x_m, last.robot.z_m, last.robot.theta_rad, pose.x_m,
                  pose.z_m, pose.theta_rad));
  REQUIRE(last.pose_valid);
  CHECK(lost == 0);
  CHECK(with_pose > 120);
  CHECK(std::hypot(last.robot.x_m - pose.x_m, last.robot.z_m - pose.z_m) < 0.06);
  CHECK(std::abs(last.robot.theta_rad - pose.theta_rad) < 0.02);
}

TEST_CASE("the warehouse tour's VO: metres, no loss, bit-identical with 1 and 4 threads") {
  const std::filesystem::path graph =
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/vo_warehouse_sim.yaml";
  std::map<std::string, std::uint64_t> first;
  for (int threads : {1, 4}) {
    INFO(threads << " threads");
    auto outcome = omniflow::testing::run_graph_file(
        graph, {"scheduler.duration_s=8", "scheduler.threads=" + std::to_string(threads),
                "mission.report_png=''"});
    REQUIRE(outcome.error.empty());
    const auto& estimate = outcome.poses3["vo.camera_pose"];
    const auto& truth = outcome.poses3["camera.camera_pose"];
    REQUIRE(truth.size() > 450);                     // 8 s at 60 Hz
    CHECK(estimate.size() > truth.size() * 8 / 10);  // all but the initialisation
    const auto errors =
        omniflow::evaluation::evaluate_trajectory(to_trajectory(estimate), to_trajectory(truth),
                                                  omniflow::evaluation::Alignment::kNone, 0.001);
    INFO("ATE without any alignment " << errors.ate_rmse_m << " m");
    CHECK(errors.ate_rmse_m < 0.05);  // in the simulation's own frame and in metres
    for (const char* channel :
         {"vo.camera_pose", "vo.robot_pose", "vo.status", "vo.keyframe_points"}) {
      INFO(channel);
      REQUIRE(outcome.digests.count(channel) == 1);
      if (threads == 1) {
        first[channel] = outcome.digests[channel];
      } else {
        CHECK(outcome.digests[channel] == first[channel]);
      }
    }
  }
}

TEST_CASE("images direct_vo cannot use are refused, naming the frame and the cause") {
  const std::string yaml = R"(
scheduler: {base_rate_hz: 100, duration_s: 0.2}
nodes:
  - {name: camera, plugin: synthetic_camera, rate_hz: 10, params: {width_px: 64, height_px: 48}}
  - {name: vo, plugin: direct_vo, trigger: image, deadline_s: 0}
connections:
  - camera.image -> vo.image
)";
  const auto outcome = omniflow::testing::run_graph(yaml);
  REQUIRE(outcome.reason == omniflow::StopReason::kNodeFailure);
  const std::string failure =
      outcome.scheduler->node_failure(outcome.scheduler->graph().find_node("vo"));
  INFO(failure);
  CHECK(failure.find("frame 0 carries no intrinsics") != std::string::npos);
  CHECK(omniflow::testing::check_graph(R"(
scheduler: {base_rate_hz: 100, duration_s: 0.2}
nodes:
  - {name: vo, plugin: direct_vo, trigger: image, deadline_s: 0,
     params: {min_inverse_depth: 0.5, max_inverse_depth: 0.2}}
  - {name: camera, plugin: synthetic_camera, rate_hz: 10}
connections:
  - camera.image -> vo.image
)")
            .find("error") ==
        std::string::npos);  // ranges are each valid; configure refuses the pair
  const auto refused = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 100, duration_s: 0.2}
nodes:
  - {name: camera, plugin: synthetic_camera, rate_hz: 10}
  - {name: vo, plugin: direct_vo, trigger: image, deadline_s: 0,
     params: {min_inverse_depth: 0.5, max_inverse_depth: 0.2}}
connections:
  - camera.image -> vo.image
)");
  CHECK(refused.error.find("min_inverse_depth (0.5) must be below max_inverse_depth (0.2)") !=
        std::string::npos);
  const auto too_few = omniflow::testing::run_graph(R"(
scheduler: {base_rate_hz: 100, duration_s: 0.2}
nodes:
  - {name: camera, plugin: synthetic_camera, rate_hz: 10}
  - {name: vo, plugin: direct_vo, trigger: image, deadline_s: 0, params: {point_count: 100}}
connections:
  - camera.image -> vo.image
)");
  CHECK(too_few.error.find("point_count (100) must be at least 3 x min_inliers (60): lower "
                           "min_inliers to 33") != std::string::npos);
}

namespace {
const std::filesystem::path kData = std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "../shared/data";
const std::filesystem::path kSequenceGraph =
    std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/vo_sequence.yaml";
}  // namespace

TEST_CASE("EuRoC V1_01 at rest: VO reports almost no motion and makes no new keyframes") {
  if (!std::filesystem::exists(kData / "euroc_v101_95")) FAIL("missing " << kData);
  auto outcome = omniflow::testing::run_graph_file(
      kSequenceGraph, {"camera.path=" + (kData / "euroc_v101_95").string(),
                       "camera.calibration=" + std::string(OMNIFLOW_SOURCE_DIR) +
                           "/config/cameras/euroc_cam0.yaml"});
  REQUIRE(outcome.reason == omniflow::StopReason::kFinished);
  const auto& poses = outcome.poses3["vo.camera_pose"];
  const auto& status = outcome.vo_status["vo.status"];
  // 95 frames; the last one's status would become visible 30 ms after the end of the sequence
  // ended the run (docs/scheduler.md, section 7), so 94 arrive.
  REQUIRE(status.size() >= 94);
  // Published on all but a few frames: the first, and those whose (tiny) estimated motion would
  // already depend on the unconverged depths.
  CHECK(poses.size() >= 75);
  CHECK(status.back().lost_frames == 0);
  CHECK(status.back().keyframe_index == 0);  // no keyframe churn
  double drift = 0.0;
  for (const auto& p : poses) {
    drift = std::max(drift, std::hypot(p.position_m[0] - poses.front().position_m[0],
                                       p.position_m[1] - poses.front().position_m[1],
                                       p.position_m[2] - poses.front().position_m[2]));
  }
  INFO("largest distance from the first pose: " << drift);
  // In the map's unit, the paper's mu = 1 (a metre at the prior): the room is a few metres away,
  // so this is well under a centimetre.
  CHECK(drift < 0.005);
  CHECK(outcome.scheduler->node_state(outcome.scheduler->graph().find_node("vo")) ==
        omniflow::NodeState::kStopped);
}

TEST_CASE("TUM fr1_rpy: tracked where it says so, the loss reported and the run failed") {
  if (!std::filesystem::exists(kData / "tum_fr1_rpy_200")) FAIL("missing " << kData);
  auto outcome = omniflow::testing::run_graph_file(kSequenceGraph, {});
  const auto estimate = to_trajectory(outcome.poses3["vo.camera_pose"]);
  const auto truth = to_trajectory(outcome.poses3["camera.ground_truth"]);
  REQUIRE(estimate.size() > 60);
  const auto errors = omniflow::evaluation::evaluate_trajectory(
      estimate, truth, omniflow::evaluation::Alignment::kSim3, 0.02);
  INFO(estimate.size() << " poses; ATE after Sim(3) " << errors.ate_rmse_m << " m");
  CHECK(errors.ate_rmse_m < 0.08);  // no silent divergence in what was published
  // Rolling shutter and 1 rad/s: frames are lost, and the run says so (lost_is_failure).
  CHECK(outcome.error.find("tracking was lost on") != std::string::npos);
}

TEST_CASE("KITTI 06 at 1.2 m a frame: two views start it, and what is published is sound") {
  if (!std::filesystem::exists(kData / "kitti06_51_stereo")) FAIL("missing " << kData);
  auto run = [&](bool two_view_initialisation) {
    return omniflow::testing::run_graph_file(
        kSequenceGraph,
        {"camera.path=" + (kData / "kitti06_51_stereo").string(),
         "camera.calibration=" + std::string(OMNIFLOW_SOURCE_DIR) + "/config/cameras/kitti06.yaml",
         "vo.floor_scale=true", "vo.camera_height_m=1.65",
         fmt::format("vo.two_view_initialisation={}", two_view_initialisation)});
  };
  auto outcome = run(true);
  const auto estimate = to_trajectory(outcome.poses3["vo.camera_pose"]);
  const auto truth = to_trajectory(outcome.poses3["camera.ground_truth"]);
  REQUIRE(truth.size() == 51);
  REQUIRE(estimate.size() >= 2);
  double path_m = 0.0;  // the ground truth's length over the published span
  for (std::size_t i = 1; i < truth.size(); ++i) {
    if (truth[i].time_s < estimate.front().time_s - 0.02 ||
        truth[i - 1].time_s > estimate.back().time_s + 0.02)
      continue;
    path_m += (truth[i].position - truth[i - 1].position).norm();
  }
  const auto errors = omniflow::evaluation::evaluate_trajectory(
      estimate, truth, omniflow::evaluation::Alignment::kSim3, 0.02);
  INFO(estimate.size() << " poses over " << path_m << " m; ATE after Sim(3) " << errors.ate_rmse_m
                       << " m, scale " << errors.scale);
  CHECK(estimate.size() >= 30);
  CHECK(path_m > 40.0);
  CHECK(errors.ate_rmse_m < 0.03 * path_m);
  // The floor 1.65 m below the camera gives metres: Sim(3) finds little left to correct.
  CHECK(std::abs(errors.scale - 1.0) < 0.1);
  CHECK(outcome.error.find("tracking was lost on") != std::string::npos);  // and says so
  // The paper's start publishes nothing here.
  auto paper = run(false);
  CHECK(paper.poses3["vo.camera_pose"].size() < 5);
}

TEST_CASE("a recorded VO run replays bit for bit, and a changed VO parameter is located") {
  if (!std::filesystem::exists(kData / "euroc_v101_95")) FAIL("missing " << kData);
  const auto dir = omniflow::testing::make_temp_dir("vo-replay");
  const auto log = dir / "euroc.mcap";
  const std::string sequence =
      fmt::format("--set camera.path={} --set camera.calibration={}/config/cameras/euroc_cam0.yaml",
                  (kData / "euroc_v101_95").string(), OMNIFLOW_SOURCE_DIR);
  std::string output;
  REQUIRE(omniflow::testing::run_cli(fmt::format("run -q {} {} --record {}",
                                                 kSequenceGraph.string(), sequence, log.string()),
                                     output) == 0);
  INFO(output);
  CHECK(omniflow::testing::run_cli("replay " + log.string() + " --verify", output) == 0);
  CHECK(output.find("0 differ") != std::string::npos);
  CHECK(omniflow::testing::run_cli(
            "replay " + log.string() + " --verify --set vo.photometric_noise=3.5", output) == 6);
  CHECK(output.find("first divergence: node 'vo'") != std::string::npos);

  // A VO pose is published 30 ms after its image (the node's deadline); the TUM export stamps it
  // with its image's time, so that it pairs with its own ground-truth pose (frames are 50 ms
  // apart here: the log time would be 30 ms off). The image stamps are the status's.
  std::string exported;
  REQUIRE(omniflow::testing::run_cli("log export " + log.string() + " --channel vo.status --csv",
                                     exported) == 0);
  std::set<std::string> image_stamps;
  {
    std::istringstream lines(exported);
    std::string line;
    std::getline(lines, line);
    REQUIRE(line.rfind("log_time_ns,header.stamp_ns,", 0) == 0);
    while (std::getline(lines, line)) {
      const auto first = line.find(','), second = line.find(',', first + 1);
      if (first == std::string::npos || second == std::string::npos) continue;
      const double stamp_ns = std::stod(line.substr(first + 1, second - first - 1));
      image_stamps.insert(fmt::format("{:.9f}", stamp_ns * 1e-9));
    }
  }
  REQUIRE(omniflow::testing::run_cli(
              "log export " + log.string() + " --channel vo.camera_pose --tum", exported) == 0);
  std::istringstream lines(exported);
  int poses = 0;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream fields(line);
    std::string stamp, field;
    int count = 0;
    for (fields >> stamp; fields >> field;)
      ++count;
    if (count != 7) continue;  // not a pose line
    ++poses;
    INFO("VO pose at " << stamp);
    CHECK(image_stamps.count(stamp) == 1);
  }
  CHECK(poses >= 75);
  std::filesystem::remove_all(dir);
}

namespace {

/// Edges of ideal horizontal lines along the building's axes, as a level camera at `pose` sees
/// them: lines every 1.5 m on both sides and ahead, at five heights.
void add_building_lines(vo::ManhattanHeading& heading, const vo::GroundPose& pose,
                        double axes_yaw_rad) {
  const vo::SE3 camera_from_world = vo::camera_pose_in_world(pose, 0.3).inverse();
  const double c = std::cos(axes_yaw_rad), s = std::sin(axes_yaw_rad);
  const Eigen::Vector3d along(c, 0, s), across(-s, 0, c);
  for (int axis = 0; axis < 2; ++axis) {
    const Eigen::Vector3d direction = axis == 0 ? along : across;
    const Eigen::Vector3d offset_direction = axis == 0 ? across : along;
    for (double offset = -6.0; offset <= 6.0; offset += 1.5) {
      for (double height : {0.0, 0.5, 1.1, 2.0, 3.2}) {
        for (double t = -10.0; t <= 10.0; t += 0.05) {
          const Eigen::Vector3d p = Eigen::Vector3d(pose.x_m, -height, pose.z_m) +
                                    offset * offset_direction + t * direction;
          const Eigen::Vector3d a = camera_from_world * p;
          const Eigen::Vector3d b = camera_from_world * (p + 1e-3 * direction);
          if (a.z() < 0.2 || b.z() < 0.2) continue;
          const double xa = a.x() / a.z(), ya = a.y() / a.z();
          if (std::abs(xa) > 1.0 || std::abs(ya) > 0.75) continue;
          heading.add_edge(xa, ya, b.x() / b.z() - xa, b.y() / b.z() - ya, 1.0);
        }
      }
    }
  }
}

/// Free within 0.5 m: where the robot can stand.
bool clear_of_obstacles(double x_m, double z_m) {
  const omniflow::OccupancyGrid& grid = warehouse().grid;
  for (double dz = -0.5; dz <= 0.5; dz += 0.1) {
    for (double dx = -0.5; dx <= 0.5; dx += 0.1) {
      const auto cx =
          static_cast<long>(std::floor((x_m + dx - grid.origin_x_m) / grid.resolution_m));
      const auto cz =
          static_cast<long>(std::floor((z_m + dz - grid.origin_z_m) / grid.resolution_m));
      if (cx < 0 || cz < 0 || cx >= static_cast<long>(grid.width_cells) ||
          cz >= static_cast<long>(grid.height_cells) ||
          grid.cells[static_cast<std::size_t>(cz) * grid.width_cells +
                     static_cast<std::size_t>(cx)] != omniflow::OccupancyGrid::kFree)
        return false;
    }
  }
  return true;
}

vo::Settings manhattan_settings() {
  vo::Settings s = settings();
  s.planar_motion = true;
  s.manhattan_heading = true;
  return s;
}

}  // namespace

TEST_CASE("ideal lines of the building give the heading error exactly, modulo 90 degrees") {
  for (double axes : {0.0, 0.4}) {
    for (double theta : {0.0, 0.785, 1.2, -2.05, 3.0}) {
      for (double error_deg : {0.0, 0.7, -3.0}) {
        vo::ManhattanSettings settings;
        settings.axes_yaw_rad = axes;
        vo::ManhattanHeading heading(settings, 20000);
        const vo::GroundPose pose{10.0, 5.0, theta};
        add_building_lines(heading, pose, axes);
        const auto m = heading.measure(theta + error_deg * M_PI / 180.0);
        INFO("axes " << axes << " theta " << theta << " error " << error_deg);
        REQUIRE(m.has_value());
        CHECK(std::abs(m->error_rad * 180.0 / M_PI - error_deg) < 0.02);
        CHECK(m->edges > 1000);
      }
    }
  }
}

TEST_CASE("the heading measurement refuses what it cannot tell") {
  vo::ManhattanSettings settings;
  const vo::GroundPose pose{10.0, 5.0, 0.3};
  SECTION("an error beyond the search") {
    vo::ManhattanHeading heading(settings, 20000);
    add_building_lines(heading, pose, 0.0);
    CHECK_FALSE(heading.measure(0.3 + 0.2).has_value());
  }
  SECTION("too few edges") {
    settings.min_edges = 50;
    vo::ManhattanHeading heading(settings, 20000);
    for (int i = 0; i < 49; ++i)
      heading.add_edge(0.3, -0.2 - 0.001 * i, 1.0, 0.1, 1.0);
    CHECK_FALSE(heading.measure(0.3).has_value());
  }
  SECTION("edges in every direction: no peak") {
    vo::ManhattanHeading heading(settings, 20000);
    std::mt19937 random(3);
    std::uniform_real_distribution<double> position(-0.9, 0.9), angle(-M_PI, M_PI);
    for (int i = 0; i < 5000; ++i) {
      const double a = angle(random);
      heading.add_edge(position(random), position(random), std::cos(a), std::sin(a), 1.0);
    }
    CHECK_FALSE(heading.measure(0.3).has_value());
  }
  SECTION("vertical edges (the world's verticals) do not vote") {
    vo::ManhattanHeading heading(settings, 20000);
    for (int i = 0; i < 1000; ++i)
      heading.add_edge(-0.8 + 0.0016 * i, 0.3, 0.0, 1.0, 1.0);
    CHECK(heading.edges() == 0);
  }
}

TEST_CASE("the building's lines measure a keyframe's heading error in rendered views") {
  Camera camera;
  const vo::Settings s = manhattan_settings();
  // Poses anywhere the robot can stand, headings of every kind.
  std::mt19937 random(5);
  std::uniform_real_distribution<double> x(1.0, 29.0), z(1.0, 19.0), heading(-3.14, 3.14);
  int measured = 0, tried = 0;
  double squared = 0.0, worst = 0.0;
  for (int i = 0; i < 60; ++i) {
    vo::GroundPose pose{x(random), z(random), heading(random)};
    while (!clear_of_obstacles(pose.x_m, pose.z_m))
      pose = {x(random), z(random), heading(random)};
    vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
    (void)odometry.process(camera.render(pose).data(), 640, &pose);
    for (double error_deg : {0.0, 1.5, -3.0}) {
      vo::GroundPose wrong = pose;
      wrong.theta_rad += error_deg * M_PI / 180.0;
      const auto m = odometry.measure_heading(vo::camera_pose_in_world(wrong, s.camera_height_m));
      ++tried;
      if (!m) continue;
      ++measured;
      const double miss = m->error_rad * 180.0 / M_PI - error_deg;
      squared += miss * miss;
      worst = std::max(worst, std::abs(miss));
    }
  }
  const double rms = std::sqrt(squared / std::max(1, measured));
  fmt::print(
      "manhattan heading on rendered views: {} of {} measured, RMS error {:.2f} deg, worst "
      "{:.2f} deg\n",
      measured, tried, rms, worst);
  // Measured 126 of 180, 0.37 deg RMS, 1.28 deg worst; with the tracker's central differences
  // instead of Scharr's kernel, 2.3 deg RMS and 5.6 deg worst.
  CHECK(measured > tried / 2);
  CHECK(rms < 0.6);
  CHECK(worst < 2.0);
}

TEST_CASE("a building off the assumed axes gives no heading measurement from its lines") {
  // The warehouse's lines lie 20 degrees from where manhattan_axes_yaw_rad says, far beyond the
  // search: a view finds no peak, or rarely a spurious one, which the filter's gate meets.
  Camera camera;
  vo::Settings s = manhattan_settings();
  s.manhattan.axes_yaw_rad = 20.0 * M_PI / 180.0;
  int measured = 0;
  for (int i = 0; i < 8; ++i) {
    const vo::GroundPose pose{6.0 + 2.0 * i, 8.75, 0.1 * i};  // down the middle aisle
    REQUIRE(clear_of_obstacles(pose.x_m, pose.z_m));
    vo::DirectVisualOdometry odometry(s, 640, 480, Camera::intrinsics());
    (void)odometry.process(camera.render(pose).data(), 640, &pose);
    measured += odometry.measure_heading(vo::camera_pose_in_world(pose, s.camera_height_m)) ? 1 : 0;
  }
  CHECK(measured <= 2);
}

TEST_CASE("manhattan_heading needs planar motion") {
  vo::Settings s = settings();
  s.manhattan_heading = true;
  s.planar_motion = false;
  CHECK_THROWS_WITH(vo::DirectVisualOdometry(s, 640, 480, Camera::intrinsics()),
                    Catch::Contains("planar_motion"));
}
