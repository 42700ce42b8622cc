// The warehouse as the simulated robot's camera sees it: rendered from the robot's true pose,
// with exact depth and the true camera pose, and seeded sensor effects (noise, exposure change,
// vignette, motion blur). Frame n is a pure function of the pose, the world, the parameters and
// the seed, so runs repeat bit for bit.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "camera_pose.hpp"
#include "omniflow/plugin.hpp"
#include "renderer.hpp"
#include "sensor_effects.hpp"
#include "world.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kParams[] = {
    {"world", ParamType::kPath, "", nullptr, 0, 0, nullptr, "World file (config/worlds/)"},
    {"width_px", ParamType::kInt, "px", "640", 16, 4096, nullptr, "Image width"},
    {"height_px", ParamType::kInt, "px", "480", 16, 4096, nullptr, "Image height"},
    {"horizontal_fov_rad", ParamType::kDouble, "rad", "1.5707963267948966", 0.1, 3.0, nullptr,
     "Horizontal field of view of the pinhole; square pixels, principal point at the centre"},
    {"height_m", ParamType::kDouble, "m", "0.3", 0.02, 5.0, nullptr,
     "Optical centre above the floor (the paper mounts the camera at the robot's centre, "
     "optical axis horizontal and forward)"},
    {"noise_stddev", ParamType::kDouble, "grey levels", "2", 0, 50, nullptr,
     "White Gaussian pixel noise"},
    {"gain_amplitude", ParamType::kDouble, "", "0", 0, 0.9, nullptr,
     "Exposure change: the image is scaled by 1 + A sin(2 pi t / period + phase)"},
    {"gain_period_s", ParamType::kDouble, "s", "10", 0.1, 1e6, nullptr,
     "Period of the exposure change"},
    {"vignette", ParamType::kDouble, "", "0.2", 0, 1, nullptr,
     "Strength V of the fall-off 1 - V (1 - cos^4 alpha) at angle alpha from the axis"},
    {"motion_blur_samples", ParamType::kInt, "", "1", 1, 16, nullptr,
     "Renders averaged over the exposure (1: no motion blur)"},
    {"exposure_s", ParamType::kDouble, "s", "0.004", 0, 0.1, nullptr,
     "Exposure time, over which motion blur spreads"},
    {"frame_rate_hz", ParamType::kDouble, "Hz", "60", 0, 1000, nullptr,
     "Frames per second: frame k at the first release at or after k / frame_rate_hz (the node's "
     "rate_hz must be at least this); 0: a frame at every release"},
    {"publish_depth", ParamType::kBool, "", "true", 0, 0, nullptr,
     "Publish the depth image (1.2 MB a frame at 640x480: leave it off when nothing reads it "
     "and the run is recorded)"},
    {"camera_id", ParamType::kInt, "", "0", 0, 65535, nullptr, "Id written into every image"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true,
     "The robot's true pose, world frame (robot_sim.true_pose)"},
    {"image", PortDirection::kOutput, omniflow::Image::kTypeName, false,
     "Mono8 with its pinhole intrinsics"},
    {"depth", PortDirection::kOutput, omniflow::Image::kTypeName, false,
     "Depth32F: exact depth along the optical axis, metres (no noise)"},
    {"camera_pose", PortDirection::kOutput, omniflow::Pose3::kTypeName, false,
     "The camera's true pose in the world frame (child frame: camera)"},
};

class CameraSim final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    try {
      world_ = std::make_unique<omniflow::camera_sim::World>(
          omniflow::camera_sim::load_world(p.get_path("world")));
    } catch (const std::exception& e) {
      return omniflow::Status::error(e.what());
    }
    omniflow::camera_sim::CameraModel camera;
    camera.width_px = static_cast<int>(p.get_int("width_px"));
    camera.height_px = static_cast<int>(p.get_int("height_px"));
    camera.fx_px = 0.5 * camera.width_px / std::tan(0.5 * p.get_double("horizontal_fov_rad"));
    camera.fy_px = camera.fx_px;
    camera.cx_px = 0.5 * (camera.width_px - 1);
    camera.cy_px = 0.5 * (camera.height_px - 1);
    camera.height_m = p.get_double("height_m");
    if (camera.height_m >= world_->ceiling_height_m) {
      return omniflow::Status::error(
          fmt::format("height_m ({} m) must be below the world's ceiling ({} m)", camera.height_m,
                      world_->ceiling_height_m));
    }
    renderer_.emplace(*world_, camera);
    omniflow::camera_sim::SensorSettings sensor;
    sensor.noise_stddev = p.get_double("noise_stddev");
    sensor.gain_amplitude = p.get_double("gain_amplitude");
    sensor.gain_period_s = p.get_double("gain_period_s");
    sensor.vignette = p.get_double("vignette");
    sensor.seed = context.seed();
    sensor_.emplace(camera, sensor);
    blur_samples_ = static_cast<int>(p.get_int("motion_blur_samples"));
    exposure_s_ = p.get_double("exposure_s");
    camera_id_ = static_cast<std::uint32_t>(p.get_int("camera_id"));
    publish_depth_ = p.get_bool("publish_depth");
    const auto pixels = static_cast<std::size_t>(camera.width_px) * camera.height_px;
    radiance_.assign(pixels, 0.0F);
    if (blur_samples_ > 1) {
      accumulated_.assign(pixels, 0.0F);
      sample_radiance_.assign(pixels, 0.0F);
      sample_depth_.assign(pixels, 0.0F);
    }
    pose_in_ = context.input<omniflow::PlanarPose>("pose");
    image_out_ = context.output<omniflow::Image>("image");
    depth_out_ = context.output<omniflow::Image>("depth");
    camera_pose_out_ = context.output<omniflow::Pose3>("camera_pose");
    frame_rate_hz_ = p.get_double("frame_rate_hz");
    const double release_rate_hz =
        context.period_ns() > 0 ? 1e9 / static_cast<double>(context.period_ns()) : 0.0;
    if (frame_rate_hz_ > 0.0 && frame_rate_hz_ > release_rate_hz) {
      return omniflow::Status::error(fmt::format(
          "frame_rate_hz ({} Hz) is above the node's rate_hz ({} Hz): give the node a rate_hz of "
          "at least {} (the base rate is usual), or lower frame_rate_hz",
          frame_rate_hz_, release_rate_hz, frame_rate_hz_));
    }
    period_s_ = frame_rate_hz_ > 0.0 ? 1.0 / frame_rate_hz_
                                     : static_cast<double>(context.period_ns()) * 1e-9;
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const omniflow::PlanarPose* pose = pose_in_.get();
    if (pose == nullptr) return omniflow::Status::ok();  // no robot yet: no picture
    // 60 Hz has no whole-nanosecond period, so frames fall on the first release at or after
    // k / frame_rate_hz, exactly as robot_sim's 60 Hz pose sensor does.
    if (frame_rate_hz_ > 0.0) {
      const auto due_ns = static_cast<std::int64_t>(
          std::ceil(static_cast<double>(frames_) * 1e9 / frame_rate_hz_ - 1e-3));
      if (context.time_ns < due_ns) return omniflow::Status::ok();
    }
    const std::uint64_t frame_index = frames_++;
    const auto& camera = renderer_->camera();
    const auto width = static_cast<std::uint32_t>(camera.width_px);
    const auto height = static_cast<std::uint32_t>(camera.height_px);
    const std::size_t pixels = static_cast<std::size_t>(width) * height;
    const omniflow::Header header{context.time_ns, static_cast<std::uint32_t>(frame_index),
                                  omniflow::Frame::kCamera};
    const omniflow::PinholeIntrinsics intrinsics{camera.fx_px, camera.fy_px, camera.cx_px,
                                                 camera.cy_px};

    omniflow::Image& depth = publish_depth_ ? depth_out_.write() : depth_scratch_image_;
    fill_header(depth, header, width, height, width * 4, omniflow::PixelFormat::kDepth32F,
                intrinsics);
    depth.data.resize(pixels * sizeof(float));
    float* depth_m = reinterpret_cast<float*>(depth.data.data());
    renderer_->render(pose->x_m, pose->z_m, pose->theta_rad, radiance_.data(), depth_m);
    if (blur_samples_ > 1) blur(*pose);
    previous_pose_ = *pose;
    has_previous_pose_ = true;

    if (image_out_) {
      omniflow::Image& image = image_out_.write();
      fill_header(image, header, width, height, width, omniflow::PixelFormat::kMono8, intrinsics);
      image.data.resize(pixels);
      sensor_->apply(radiance_.data(), context.time_ns, frame_index, image.data.data());
    }
    if (camera_pose_out_) {
      omniflow::Pose3& out = camera_pose_out_.write();
      out.header = {context.time_ns, header.sequence_number, omniflow::Frame::kWorld};
      out.child_frame = omniflow::Frame::kCamera;
      out.position_m = {pose->x_m, -camera.height_m, pose->z_m};
      out.orientation_wxyz = omniflow::camera_sim::camera_orientation_wxyz(pose->theta_rad);
    }
    return omniflow::Status::ok();
  }

 private:
  void fill_header(omniflow::Image& image, const omniflow::Header& header, std::uint32_t width,
                   std::uint32_t height, std::uint32_t stride, omniflow::PixelFormat format,
                   const omniflow::PinholeIntrinsics& intrinsics) const {
    image.header = header;
    image.camera_id = camera_id_;
    image.width_px = width;
    image.height_px = height;
    image.stride_bytes = stride;
    image.format = format;
    image.intrinsics = intrinsics;
  }

  /// Averages renders over the exposure, centred on the frame's pose and spread along the
  /// motion since the previous frame (constant velocity over the exposure). The depth stays the
  /// centre's: depth is exact, not blurred.
  void blur(const omniflow::PlanarPose& pose) {
    if (!has_previous_pose_ || exposure_s_ <= 0.0 || period_s_ <= 0.0) return;
    const double scale = exposure_s_ / period_s_;
    const double dtheta = std::remainder(pose.theta_rad - previous_pose_.theta_rad, 2.0 * M_PI);
    std::fill(accumulated_.begin(), accumulated_.end(), 0.0F);
    for (int k = 0; k < blur_samples_; ++k) {
      const double s = scale * (static_cast<double>(k) / (blur_samples_ - 1) - 0.5);
      renderer_->render(pose.x_m + s * (pose.x_m - previous_pose_.x_m),
                        pose.z_m + s * (pose.z_m - previous_pose_.z_m), pose.theta_rad + s * dtheta,
                        sample_radiance_.data(), sample_depth_.data());
      for (std::size_t i = 0; i < accumulated_.size(); ++i)
        accumulated_[i] += sample_radiance_[i];
    }
    const float inverse = 1.0F / static_cast<float>(blur_samples_);
    for (std::size_t i = 0; i < radiance_.size(); ++i)
      radiance_[i] = accumulated_[i] * inverse;
  }

  std::unique_ptr<omniflow::camera_sim::World> world_;
  std::optional<omniflow::camera_sim::Renderer> renderer_;
  std::optional<omniflow::camera_sim::SensorEffects> sensor_;
  std::vector<float> radiance_, accumulated_, sample_radiance_, sample_depth_;
  omniflow::Image depth_scratch_image_;  // depth, when nobody reads the depth port
  int blur_samples_ = 1;
  double exposure_s_ = 0.0, period_s_ = 0.0;
  double frame_rate_hz_ = 60.0;
  std::uint64_t frames_ = 0;
  std::uint32_t camera_id_ = 0;
  bool publish_depth_ = true;
  omniflow::PlanarPose previous_pose_;
  bool has_previous_pose_ = false;
  omniflow::Input<omniflow::PlanarPose> pose_in_;
  omniflow::Output<omniflow::Image> image_out_;
  omniflow::Output<omniflow::Image> depth_out_;
  omniflow::Output<omniflow::Pose3> camera_pose_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(
    CameraSim, "camera_sim", "1.0.0",
    "The warehouse rendered from the robot's true pose: image, exact depth, camera pose", kParams,
    kPorts)
