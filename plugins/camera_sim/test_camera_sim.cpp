// camera_sim: depth against ray geometry computed here independently, the image against the
// projection of a known textured point, determinism, the noise it promises, and world errors.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <fmt/format.h>
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "camera_pose.hpp"
#include "graph_harness.hpp"
#include "omniflow/drivers/camera_calibration.hpp"
#include "renderer.hpp"
#include "world.hpp"

namespace {

namespace fs = std::filesystem;
using omniflow::camera_sim::CameraModel;
using omniflow::camera_sim::Renderer;

constexpr double kCeiling = 4.0;

/// A 10 m x 10 m room (0.1 m cells) with walls one cell thick and one box at
/// x in [6, 7), z in [4, 6), 1.5 m tall; flat textures unless `box_texture` names an image.
fs::path write_room(const std::string& box_texture = "{procedural: flat, mean: 80}") {
  const fs::path dir = omniflow::testing::make_temp_dir("room");
  std::string pgm = "P5\n100 100\n255\n";
  for (int row = 99; row >= 0; --row) {  // PGM's top row is the largest z
    for (int c = 0; c < 100; ++c) {
      const bool wall = row == 0 || row == 99 || c == 0 || c == 99;
      const bool box = c >= 60 && c < 70 && row >= 40 && row < 60;
      pgm += static_cast<char>(wall || box ? 0 : 254);
    }
  }
  std::ofstream(dir / "room.pgm", std::ios::binary) << pgm;
  std::ofstream(dir / "room.yaml") << "image: room.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"
                                      "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
  std::ofstream(dir / "world.yaml")
      << fmt::format(R"(map: room.yaml
ceiling_height_m: {}
floor_texture: floor
ceiling_texture: ceiling
obstacle: {{height_m: 1.5, texture: box}}
regions:
  - {{name: walls, x_m: [-1, 0.1], z_m: [-1, 11], height_m: {}, texture: wall}}
  - {{name: walls, x_m: [9.9, 11], z_m: [-1, 11], height_m: {}, texture: wall}}
  - {{name: walls, x_m: [-1, 11], z_m: [-1, 0.1], height_m: {}, texture: wall}}
  - {{name: walls, x_m: [-1, 11], z_m: [9.9, 11], height_m: {}, texture: wall}}
textures:
  floor: {{procedural: flat, mean: 40}}
  ceiling: {{procedural: flat, mean: 200}}
  wall: {{procedural: flat, mean: 120}}
  box: {}
)",
                     kCeiling, kCeiling, kCeiling, kCeiling, kCeiling, box_texture);
  return dir / "world.yaml";
}

struct Box {
  double x0, x1, y0, y1, z0, z1;  // world frame, y down (floor at 0)
};

/// Independent ray casting: the nearest of floor, ceiling and every box, by the slab method.
double expected_depth(const CameraModel& camera, double x, double z, double theta, int u, int v) {
  const double f[3] = {std::cos(theta), 0.0, std::sin(theta)};
  const double r[3] = {std::sin(theta), 0.0, -std::cos(theta)};
  const double a = (u - camera.cx_px) / camera.fx_px, b = (v - camera.cy_px) / camera.fy_px;
  const double origin[3] = {x, -camera.height_m, z};
  double direction[3];
  for (int i = 0; i < 3; ++i)
    direction[i] = f[i] + a * r[i] + (i == 1 ? b : 0.0);
  double best = std::numeric_limits<double>::infinity();
  if (direction[1] > 0) best = std::min(best, camera.height_m / direction[1]);  // floor
  if (direction[1] < 0)
    best = std::min(best, (kCeiling - camera.height_m) / -direction[1]);  // ceiling
  const Box boxes[] = {{6.0, 7.0, -1.5, 0.0, 4.0, 6.0},
                       {-1, 0.1, -kCeiling, 0, -1, 11},
                       {9.9, 11, -kCeiling, 0, -1, 11},
                       {-1, 11, -kCeiling, 0, -1, 0.1},
                       {-1, 11, -kCeiling, 0, 9.9, 11}};
  for (const Box& box : boxes) {
    const double lo[3] = {box.x0, box.y0, box.z0}, hi[3] = {box.x1, box.y1, box.z1};
    double t_near = 0.0, t_far = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 3; ++i) {
      if (direction[i] == 0.0) {
        if (origin[i] < lo[i] || origin[i] > hi[i]) t_near = t_far + 1;
        continue;
      }
      double t0 = (lo[i] - origin[i]) / direction[i], t1 = (hi[i] - origin[i]) / direction[i];
      if (t0 > t1) std::swap(t0, t1);
      t_near = std::max(t_near, t0);
      t_far = std::min(t_far, t1);
    }
    if (t_near <= t_far) best = std::min(best, t_near);
  }
  return best;  // the forward component of the direction is 1: t is the depth
}

CameraModel small_camera() {
  CameraModel camera;
  camera.width_px = 160;
  camera.height_px = 120;
  camera.fx_px = camera.fy_px = 80.0;
  camera.cx_px = 79.5;
  camera.cy_px = 59.5;
  camera.height_m = 0.3;
  return camera;
}

}  // namespace

TEST_CASE("rendered depth equals independent ray geometry, from many poses and cameras") {
  const auto world = omniflow::camera_sim::load_world(write_room());
  // The edges of the declared ranges too: a camera nearly on the floor, one above the box (its
  // top is then seen), one just under the ceiling, the narrowest and the widest field of view.
  struct Setup {
    double height_m, fov_rad;
  };
  for (const Setup& setup : {Setup{0.3, M_PI / 2}, Setup{0.02, 0.1}, Setup{2.0, 2.0},
                             Setup{3.9, 3.0}, Setup{1.0, M_PI / 2}}) {
    CameraModel camera = small_camera();
    camera.height_m = setup.height_m;
    camera.fx_px = camera.fy_px = 0.5 * camera.width_px / std::tan(0.5 * setup.fov_rad);
    Renderer renderer(world, camera);
    std::vector<float> radiance(160 * 120), depth(160 * 120);
    int checked = 0, matched = 0;
    for (const auto& [x, z, theta] : std::vector<std::array<double, 3>>{{2.0, 5.0, 0.0},
                                                                        {2.0, 5.0, 0.3},
                                                                        {5.0, 2.0, 1.2},
                                                                        {8.5, 8.0, -2.4},
                                                                        {3.3, 7.7, 3.0},
                                                                        {5.5, 5.0, 0.05},
                                                                        {1.0, 1.0, 0.785398}}) {
      renderer.render(x, z, theta, radiance.data(), depth.data());
      for (int v = 0; v < 120; ++v) {
        for (int u = 0; u < 160; ++u) {
          const double expected = expected_depth(camera, x, z, theta, u, v);
          const double got = depth[static_cast<std::size_t>(v) * 160 + u];
          ++checked;
          if (std::abs(got - expected) <= 1e-4 * expected + 1e-5) ++matched;
        }
      }
    }
    // Rays that graze an edge may take the other surface: a handful of pixels, never more.
    INFO("camera " << setup.height_m << " m up, FOV " << setup.fov_rad << " rad: " << matched
                   << " of " << checked << " pixels match");
    CHECK(matched >= checked - checked / 500);
  }
}

TEST_CASE("a textured point appears where the pinhole projects it") {
  // A dark texture with a bright 5x5-texel spot, on the box's west face (x = 6).
  const fs::path dir = omniflow::testing::make_temp_dir("spot");
  cv::Mat spot(256, 256, CV_8UC1, cv::Scalar(20));
  const int si = 96, sj = 200;  // spot centre texel (column s, row t): 0.87 m up the face
  spot(cv::Rect(si - 2, sj - 2, 5, 5)).setTo(cv::Scalar(250));
  cv::imwrite((dir / "spot.png").string(), spot);
  const auto world = omniflow::camera_sim::load_world(
      write_room(fmt::format("{{image: {}, size_m: 4.0}}", (dir / "spot.png").string())));
  // The face's texture coordinates: s = z (m), t = ceiling - height (m); 64 texels per metre.
  const double spot_z = (si + 0.5) / 64.0, spot_height = kCeiling - (sj + 0.5) / 64.0;
  REQUIRE(spot_z > 4.0 - 4.0);  // within one tile from z = 0: the tile covers z in [4, 8) too
  const double world_z = spot_z + 4.0;  // the tile repeats every 4 m; the face spans z 4-6
  const CameraModel camera = small_camera();
  Renderer renderer(world, camera);
  std::vector<float> radiance(160 * 120), depth(160 * 120);
  for (const auto& [x, z, theta] :
       std::vector<std::array<double, 3>>{{4.0, 5.0, 0.0}, {3.0, 4.0, 0.4}, {4.5, 6.5, -0.5}}) {
    renderer.render(x, z, theta, radiance.data(), depth.data());
    // Pinhole projection of the spot's centre (x = 6, height spot_height, z = world_z).
    const double d[3] = {6.0 - x, -spot_height + camera.height_m, world_z - z};
    const double xc = d[0] * std::sin(theta) - d[2] * std::cos(theta);
    const double yc = d[1];
    const double zc = d[0] * std::cos(theta) + d[2] * std::sin(theta);
    const double u = camera.fx_px * xc / zc + camera.cx_px,
                 v = camera.fy_px * yc / zc + camera.cy_px;
    REQUIRE(u > 2);
    REQUIRE(u < 157);
    double sum = 0, su = 0, sv = 0;
    for (int row = 0; row < 120; ++row) {
      for (int col = 0; col < 160; ++col) {
        const double w =
            std::max(0.0F, radiance[static_cast<std::size_t>(row) * 160 + col] - 200.0F);
        sum += w, su += w * col, sv += w * row;
      }
    }
    REQUIRE(sum > 0);
    INFO("pose " << x << ", " << z << ", " << theta << ": projected (" << u << ", " << v
                 << "), found (" << su / sum << ", " << sv / sum << ")");
    CHECK(std::hypot(su / sum - u, sv / sum - v) < 0.5);
  }
}

TEST_CASE("the camera pose is the level camera at the robot's pose") {
  for (double theta : {0.0, 0.7, -2.0, 3.1}) {
    const auto q = omniflow::camera_sim::camera_orientation_wxyz(theta);
    // Rotate the camera's z axis (0, 0, 1) by q: it must be the heading (cos, 0, sin).
    const double w = q[0], y = q[2];
    const double forward_x = 2.0 * w * y, forward_z = 1.0 - 2.0 * y * y;
    CHECK(forward_x == Approx(std::cos(theta)).margin(1e-12));
    CHECK(forward_z == Approx(std::sin(theta)).margin(1e-12));
    // And its x axis (1, 0, 0) is (sin, 0, -cos).
    CHECK(1.0 - 2.0 * y * y == Approx(std::sin(theta)).margin(1e-12));
    CHECK(-2.0 * w * y == Approx(-std::cos(theta)).margin(1e-12));
  }
}

namespace {
std::string camera_graph(const std::string& world, const std::string& camera_params = "",
                         double duration = 0.2) {
  return fmt::format(R"(
scheduler: {{base_rate_hz: 1000, duration_s: {}, seed: 3}}
nodes:
  - {{name: robot, plugin: robot_sim, rate_hz: 1000, deadline_s: 0,
     params: {{start_x_m: 2.0, start_z_m: 1.5, start_theta_rad: 0.3, pose_rate_hz: 0}}}}
  - name: camera
    plugin: camera_sim
    rate_hz: 1000
    params: {{world: "{}"{}}}
connections:
  - robot.true_pose -> camera.pose
)",
                     duration, world, camera_params);
}
std::string warehouse_world() {
  return std::string(OMNIFLOW_SOURCE_DIR) + "/config/worlds/warehouse.yaml";
}
}  // namespace

TEST_CASE("camera_sim in a graph: 60 Hz image, depth and pose, the same with one thread or two") {
  const auto a = omniflow::testing::run_graph(camera_graph(warehouse_world()));
  INFO(a.error);
  REQUIRE(a.error.empty());
  const auto& images = a.images.at("camera.image");
  CHECK(images.size() == 12);  // 0.2 s at 60 Hz
  CHECK(a.images.at("camera.depth").size() == 12);
  CHECK(images[0].format == omniflow::PixelFormat::kMono8);
  CHECK(a.images.at("camera.depth")[0].format == omniflow::PixelFormat::kDepth32F);
  const auto& pose = a.poses3.at("camera.camera_pose")[0];
  CHECK(pose.position_m[0] == 2.0);
  CHECK(pose.position_m[1] == -0.3);
  const auto b =
      omniflow::testing::run_graph(camera_graph(warehouse_world()), {"scheduler.threads=2"});
  REQUIRE(b.error.empty());
  CHECK(a.combined_digest == b.combined_digest);
  // Another seed changes the noise, and only the noise.
  const auto c =
      omniflow::testing::run_graph(camera_graph(warehouse_world()), {"scheduler.seed=4"});
  CHECK(c.digests.at("camera.image") != a.digests.at("camera.image"));
  CHECK(c.digests.at("camera.depth") == a.digests.at("camera.depth"));
  // The image has the gradients direct VO needs: a good share of strongly textured pixels.
  const auto& frame = images[3].data;
  int strong = 0;
  for (std::size_t v = 1; v + 1 < 480; ++v)
    for (std::size_t u = 1; u + 1 < 640; ++u)
      strong += std::abs(frame[v * 640 + u + 1] - frame[v * 640 + u - 1]) +
                    std::abs(frame[(v + 1) * 640 + u] - frame[(v - 1) * 640 + u]) >
                24;
  INFO(strong << " pixels with a gradient over 24 grey levels");
  CHECK(strong > 640 * 480 / 20);
}

TEST_CASE("config/cameras/sim.yaml is what camera_sim publishes at its defaults") {
  const auto outcome = omniflow::testing::run_graph(camera_graph(warehouse_world(), "", 0.02));
  REQUIRE(outcome.error.empty());
  const auto& k = outcome.images.at("camera.image")[0].intrinsics;
  const auto sim = omniflow::drivers::load_camera_calibration(fs::path(OMNIFLOW_SOURCE_DIR) /
                                                              "config" / "cameras" / "sim.yaml");
  CHECK(sim.width_px == 640);
  CHECK(sim.height_px == 480);
  CHECK(sim.camera_matrix(0, 0) == Approx(k.fx_px).epsilon(1e-12));
  CHECK(sim.camera_matrix(1, 1) == Approx(k.fy_px).epsilon(1e-12));
  CHECK(sim.camera_matrix(0, 2) == k.cx_px);
  CHECK(sim.camera_matrix(1, 2) == k.cy_px);
  CHECK_FALSE(sim.has_distortion());
}

TEST_CASE("noise, gain and vignette do what their parameters say") {
  const std::string room = write_room().string();
  const std::string clean = ", noise_stddev: 0, vignette: 0";
  const auto base = omniflow::testing::run_graph(camera_graph(room, clean, 0.05));
  const auto noisy =
      omniflow::testing::run_graph(camera_graph(room, ", noise_stddev: 6, vignette: 0", 0.05));
  REQUIRE(base.error.empty());
  REQUIRE(noisy.error.empty());
  const auto& a = base.images.at("camera.image")[1].data;
  const auto& b = noisy.images.at("camera.image")[1].data;
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(b[i]) - a[i];
    sum += d, sum2 += d * d;
  }
  const double n = static_cast<double>(a.size());
  const double stddev = std::sqrt(sum2 / n - (sum / n) * (sum / n));
  CHECK(stddev == Approx(6.0).epsilon(0.05));
  CHECK(std::abs(sum / n) < 0.1);
  // Two frames have different noise.
  CHECK(noisy.images.at("camera.image")[1].data != noisy.images.at("camera.image")[2].data);
  // Vignette: the corners darken by the cos^4 law, the centre does not.
  const auto vignetted =
      omniflow::testing::run_graph(camera_graph(room, ", noise_stddev: 0, vignette: 1", 0.05));
  const auto& c = vignetted.images.at("camera.image")[1].data;
  CHECK(c[240 * 640 + 320] == Approx(a[240 * 640 + 320]).margin(1));
  const double corner_ratio = static_cast<double>(c[5 * 640 + 5]) / a[5 * 640 + 5];
  const double x = (5 - 319.5) / 320.0, y = (5 - 239.5) / 320.0, cos2 = 1.0 / (1 + x * x + y * y);
  CHECK(corner_ratio == Approx(cos2 * cos2).margin(0.02));
  // Gain: 1 + A sin(...) bounds every frame's mean.
  const auto gained = omniflow::testing::run_graph(
      camera_graph(room, clean + ", gain_amplitude: 0.5, gain_period_s: 0.2", 0.2));
  double lowest = 1e9, highest = 0;
  double base_mean = 0;
  for (auto v : a)
    base_mean += v;
  base_mean /= n;
  for (const auto& image : gained.images.at("camera.image")) {
    double mean = 0;
    for (auto v : image.data)
      mean += v;
    mean /= n;
    lowest = std::min(lowest, mean / base_mean);
    highest = std::max(highest, mean / base_mean);
  }
  CHECK(lowest > 0.45);
  CHECK(lowest < 0.75);
  CHECK(highest > 1.25);
}

TEST_CASE("motion blur smears the image along the motion, and not the depth") {
  auto with = [&](int samples) {
    return omniflow::testing::run_graph(fmt::format(R"(
scheduler: {{base_rate_hz: 1000, duration_s: 0.1, seed: 3}}
nodes:
  - {{name: turn, plugin: pose_source, rate_hz: 1000, deadline_s: 0,
     params: {{x_m: 2.0, z_m: 1.5, omega_rad_per_s: 2.0}}}}
  - name: camera
    plugin: camera_sim
    rate_hz: 1000
    params: {{world: "{}", noise_stddev: 0, motion_blur_samples: {}, exposure_s: 0.016}}
connections:
  - turn.pose -> camera.pose
)",
                                                    warehouse_world(), samples));
  };
  const auto sharp = with(1), blurred = with(8);
  REQUIRE(sharp.error.empty());
  REQUIRE(blurred.error.empty());
  CHECK(sharp.digests.at("camera.depth") == blurred.digests.at("camera.depth"));
  auto gradient = [](const std::vector<std::uint8_t>& image) {
    double sum = 0;
    for (std::size_t i = 1; i < image.size(); ++i)
      sum += std::abs(image[i] - image[i - 1]);
    return sum;
  };
  const auto& s = sharp.images.at("camera.image").back().data;
  const auto& b = blurred.images.at("camera.image").back().data;
  CHECK(gradient(b) < 0.9 * gradient(s));
}

TEST_CASE("a broken world file names the file, the line and the cause") {
  const fs::path world = write_room();
  auto error_of = [&](const std::string& from, const std::string& to) {
    std::ifstream in(world);
    std::string text((std::istreambuf_iterator<char>(in)), {});
    const auto at = text.find(from);
    REQUIRE(at != std::string::npos);
    text = text.substr(0, at) + to + text.substr(at + from.size());
    const fs::path broken = world.parent_path() / "broken.yaml";
    std::ofstream(broken) << text;
    try {
      omniflow::camera_sim::load_world(broken);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK_THAT(error_of("floor_texture: floor", "floor_texture: marble"),
             Catch::Contains("broken.yaml:3:") && Catch::Contains("no texture named 'marble'"));
  CHECK_THAT(error_of("x_m: [-1, 0.1]", "x_m: [1, 0.1]"),
             Catch::Contains("broken.yaml:7:") && Catch::Contains("min < max"));
  CHECK_THAT(error_of("height_m: 1.5", "height_m: 9"),
             Catch::Contains("height_m must be in (0, ceiling_height_m = 4] m, got 9"));
  CHECK_THAT(error_of("map: room.yaml", "map: nowhere.yaml"),
             Catch::Contains("broken.yaml:1:") && Catch::Contains("its map does not load"));
  CHECK_THAT(error_of("{procedural: flat, mean: 40}", "{procedural: marble}"),
             Catch::Contains("unknown procedural texture 'marble'"));
  CHECK_THAT(error_of("{procedural: flat, mean: 120}", "{image: missing.png}"),
             Catch::Contains("missing.png does not exist"));
}
