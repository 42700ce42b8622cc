// Camera benchmark: camera_sim's rendering time per frame (p50, p99) over a sweep of resolutions
// and fields of view, from seeded poses in the free space of the warehouse; and the frame rate
// camera_sequence sustains from disk, with undistortion, on each sequence in ../shared/data.
// Prints figures; asserts nothing.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omniflow/drivers/camera_calibration.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/scheduler.hpp"
#include "renderer.hpp"
#include "sensor_effects.hpp"
#include "world.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const auto index =
      static_cast<std::size_t>(std::ceil(p * static_cast<double>(values.size()))) - 1;
  return values[std::min(index, values.size() - 1)];
}

struct Pose {
  double x, z, theta;
};

/// Seeded poses at least 0.4 m from every obstacle: where the robot can be.
std::vector<Pose> free_poses(const omniflow::camera_sim::World& world, int count,
                             std::uint64_t seed) {
  const auto& g = world.grid;
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> x(g.origin_x_m,
                                           g.origin_x_m + g.width_cells * g.resolution_m);
  std::uniform_real_distribution<double> z(g.origin_z_m,
                                           g.origin_z_m + g.height_cells * g.resolution_m);
  std::uniform_real_distribution<double> heading(-M_PI, M_PI);
  auto clear = [&](double px, double pz) {
    const int reach = static_cast<int>(std::ceil(0.4 / g.resolution_m));
    const int c = static_cast<int>((px - g.origin_x_m) / g.resolution_m);
    const int r = static_cast<int>((pz - g.origin_z_m) / g.resolution_m);
    for (int dr = -reach; dr <= reach; ++dr)
      for (int dc = -reach; dc <= reach; ++dc) {
        const int cc = c + dc, rr = r + dr;
        if (cc < 0 || rr < 0 || cc >= static_cast<int>(g.width_cells) ||
            rr >= static_cast<int>(g.height_cells))
          return false;
        if (g.cells[static_cast<std::size_t>(rr) * g.width_cells + cc] !=
            omniflow::OccupancyGrid::kFree)
          return false;
      }
    return true;
  };
  std::vector<Pose> poses;
  while (static_cast<int>(poses.size()) < count) {
    const double px = x(random), pz = z(random);
    if (clear(px, pz)) poses.push_back({px, pz, heading(random)});
  }
  return poses;
}

void bench_rendering(const fs::path& world_file, int frames, int passes) {
  const auto world = omniflow::camera_sim::load_world(world_file);
  const auto poses = free_poses(world, frames, 1);
  fmt::print(
      "camera_sim rendering, {} seeded poses in {}, one core, radiance + depth + sensor effects "
      "(best of {} passes)\n",
      frames, world_file.filename().string(), passes);
  fmt::print(
      "| resolution | horizontal FOV | camera height | render p50 | render p99 | with sensor "
      "effects p50 | p99 "
      "|\n");
  fmt::print("|---|---|---|---|---|---|---|\n");
  struct Case {
    int width, height;
    double fov_deg;
    double height_m = 0.3;
  };
  // Resolutions and fields of view, then camera heights across the declared range (above the
  // racks' 3.2 m their tops are seen too), and the widest image the parameters allow.
  for (const Case& c :
       {Case{320, 240, 90}, Case{640, 480, 60}, Case{640, 480, 90}, Case{640, 480, 120},
        Case{752, 480, 90}, Case{1280, 720, 90}, Case{640, 480, 90, 0.02}, Case{640, 480, 90, 1.5},
        Case{640, 480, 90, 4.0}, Case{4096, 16, 90}}) {
    omniflow::camera_sim::CameraModel camera;
    camera.height_m = c.height_m;
    camera.width_px = c.width;
    camera.height_px = c.height;
    camera.fx_px = camera.fy_px = 0.5 * c.width / std::tan(0.5 * c.fov_deg * M_PI / 180.0);
    camera.cx_px = 0.5 * (c.width - 1);
    camera.cy_px = 0.5 * (c.height - 1);
    omniflow::camera_sim::Renderer renderer(world, camera);
    const omniflow::camera_sim::SensorEffects sensor(camera, {});
    const auto pixels = static_cast<std::size_t>(c.width) * c.height;
    std::vector<float> radiance(pixels), depth(pixels);
    std::vector<std::uint8_t> image(pixels);
    // The pass with the lowest median is kept: neighbours on a shared VM slow whole seconds
    // down, and the figure wanted is what the code costs, not what the neighbours did.
    std::vector<double> render_ms, total_ms;
    for (int pass = 0; pass < passes; ++pass) {
      std::vector<double> pass_render, pass_total;
      for (int k = 0; k < frames; ++k) {
        const Pose& p = poses[static_cast<std::size_t>(k)];
        const auto t0 = Clock::now();
        renderer.render(p.x, p.z, p.theta, radiance.data(), depth.data());
        const auto t1 = Clock::now();
        sensor.apply(radiance.data(), k * 16'666'667LL, static_cast<std::uint64_t>(k),
                     image.data());
        const auto t2 = Clock::now();
        pass_render.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        pass_total.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
      }
      if (render_ms.empty() || percentile(pass_total, 0.5) < percentile(total_ms, 0.5)) {
        render_ms = pass_render;
        total_ms = pass_total;
      }
    }
    fmt::print("| {}x{} | {:.0f} deg | {} m | {:.2f} ms | {:.2f} ms | {:.2f} ms | {:.2f} ms |\n",
               c.width, c.height, c.fov_deg, c.height_m, percentile(render_ms, 0.5),
               percentile(render_ms, 0.99), percentile(total_ms, 0.5), percentile(total_ms, 0.99));
  }
}

void bench_sequence(const std::string& name, const fs::path& folder, const fs::path& calibration) {
  if (!fs::is_directory(folder)) {
    fmt::print("| {} | (not found: {}) | | |\n", name, folder.string());
    return;
  }
  // Decoding and undistorting alone, one frame after another on this thread.
  const auto cal = omniflow::drivers::load_camera_calibration(calibration);
  const omniflow::drivers::Undistorter undistorter(cal);
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(folder))
    if (entry.path().extension() == ".png" &&
        entry.path().string().find("image_r") == std::string::npos)
      files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  cv::Mat out;
  const auto t0 = Clock::now();
  for (const auto& file : files)
    undistorter.apply(cv::imread(file.string(), cv::IMREAD_GRAYSCALE), out);
  const double decode_s = std::chrono::duration<double>(Clock::now() - t0).count();

  // The node in a graph, one frame per release, as fast as simulated time allows.
  const std::string yaml = fmt::format(R"(
scheduler: {{base_rate_hz: 1000, duration_s: 100000}}
nodes:
  - {{name: camera, plugin: camera_sequence, rate_hz: 1000, deadline_s: 0,
     params: {{path: "{}", calibration: "{}", timing: rate}}}}
)",
                                       folder.string(), calibration.string());
  const fs::path file =
      fs::temp_directory_path() / fmt::format("omniflow-bench-camera-{}.yaml", getpid());
  std::ofstream(file) << yaml;
  omniflow::Diagnostics diagnostics;
  auto loaded = omniflow::load_graph(file.string(), {}, diagnostics);
  fs::remove(file);
  if (!loaded.graph) {
    diagnostics.print(std::cerr);
    return;
  }
  omniflow::Scheduler scheduler(std::move(*loaded.graph));
  if (!scheduler.configure().is_ok() || !scheduler.start().is_ok()) return;
  const auto t1 = Clock::now();
  scheduler.run();
  const double node_s = std::chrono::duration<double>(Clock::now() - t1).count();
  (void)scheduler.stop();
  const auto frames = static_cast<double>(files.size());
  fmt::print("| {} | {}x{} | {:.0f} fps | {:.0f} fps |\n", name, cal.width_px, cal.height_px,
             frames / decode_s, frames / node_s);
}

/// One frame from the aisle between the first two racks, looking west, and its depth in
/// false colour (0-15 m), side by side: the picture in plugins/camera_sim/README.md.
void save_frame(const fs::path& world_file, const std::string& file) {
  const auto world = omniflow::camera_sim::load_world(world_file);
  omniflow::camera_sim::CameraModel camera;  // the defaults: 640x480, 90 degrees, 0.3 m
  omniflow::camera_sim::Renderer renderer(world, camera);
  const omniflow::camera_sim::SensorEffects sensor(camera, {});
  cv::Mat radiance(camera.height_px, camera.width_px, CV_32FC1),
      depth(camera.height_px, camera.width_px, CV_32FC1);
  cv::Mat image(camera.height_px, camera.width_px, CV_8UC1);
  renderer.render(12.0, 5.25, 2.9, radiance.ptr<float>(), depth.ptr<float>());
  sensor.apply(radiance.ptr<float>(), 0, 0, image.ptr<std::uint8_t>());
  cv::Mat depth8, depth_colour, grey_colour, both;
  depth.convertTo(depth8, CV_8UC1, 255.0 / 15.0);
  cv::applyColorMap(depth8, depth_colour, cv::COLORMAP_TURBO);
  cv::cvtColor(image, grey_colour, cv::COLOR_GRAY2BGR);
  cv::hconcat(grey_colour, depth_colour, both);
  cv::imwrite(file, both);
  fmt::print("wrote {}\n", file);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("camera_sim rendering time and camera_sequence playback rate");
  int frames = 300;
  std::string world = std::string(OMNIFLOW_SOURCE_DIR) + "/config/worlds/warehouse.yaml";
  std::string shared = std::string(OMNIFLOW_SOURCE_DIR) + "/../shared/data";
  app.add_option("--frames", frames, "Rendered frames per row")->check(CLI::Range(10, 100000));
  int passes = 3;
  app.add_option("--passes", passes, "Passes per row; the one with the lowest median is shown")
      ->check(CLI::Range(1, 100));
  app.add_option("--world", world, "World file")->check(CLI::ExistingFile);
  app.add_option("--data", shared, "The shared data folder (sequences)");
  std::string frame_file;
  app.add_option("--save-frame", frame_file, "Also write one frame and its depth to this PNG");
  CLI11_PARSE(app, argc, argv);
  if (!frame_file.empty()) save_frame(world, frame_file);
  bench_rendering(world, frames, passes);
  fmt::print("\ncamera_sequence playback from disk with undistortion (PNG decode + remap)\n");
  fmt::print(
      "| sequence | size | decode + undistort, one thread | the node in a graph (read-ahead "
      "thread) |\n");
  fmt::print("|---|---|---|---|\n");
  const fs::path cameras = fs::path(OMNIFLOW_SOURCE_DIR) / "config" / "cameras";
  bench_sequence("TUM fr1_rpy (200)", fs::path(shared) / "tum_fr1_rpy_200",
                 cameras / "tum_fr1.yaml");
  bench_sequence("EuRoC V1_01 (95)", fs::path(shared) / "euroc_v101_95",
                 cameras / "euroc_cam0.yaml");
  bench_sequence("KITTI 06 (51)", fs::path(shared) / "kitti06_51_stereo", cameras / "kitti06.yaml");
  return 0;
}
