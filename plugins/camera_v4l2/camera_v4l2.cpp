// A real camera (V4L2, through OpenCV's VideoCapture): capture on its own thread, the newest
// frame handed to the graph at each release (older ones counted as dropped), undistorted to the
// calibration's pinhole K straight into the output slot.
#include <time.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "omniflow/drivers/camera_calibration.hpp"
#include "omniflow/drivers/v4l2_camera.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kParams[] = {
    {"device", ParamType::kString, "", "/dev/video0", 0, 0, nullptr, "V4L2 device node"},
    {"calibration", ParamType::kPath, "", nullptr, 0, 0, nullptr,
     "Camera calibration (ROS camera_info YAML); its size must be the capture size"},
    {"width_px", ParamType::kInt, "px", "752", 1, 8192, nullptr, "Capture width"},
    {"height_px", ParamType::kInt, "px", "480", 1, 8192, nullptr, "Capture height"},
    {"fps", ParamType::kDouble, "Hz", "60", 1, 1000, nullptr, "Frame rate asked of the camera"},
    {"pixel_format", ParamType::kString, "", "GREY", 0, 0, "GREY|Y800|YUYV|MJPG",
     "V4L2 FourCC asked of the camera; colour formats are converted to grey"},
    {"exposure_s", ParamType::kDouble, "s", "0", 0, 1, nullptr,
     "Fixed exposure time; 0 leaves exposure automatic"},
    {"gain", ParamType::kDouble, "", "-1", -1, 1e6, nullptr,
     "Sensor gain in the driver's units; negative leaves it automatic"},
    {"camera_id", ParamType::kInt, "", "0", 0, 65535, nullptr, "Id written into every image"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"image", PortDirection::kOutput, omniflow::Image::kTypeName, false,
     "Mono8, undistorted, with its pinhole intrinsics; stamp: the driver's capture time on the "
     "graph's clock; published at a release only when a new frame came"},
    {"dropped", PortDirection::kOutput, omniflow::Scalar::kTypeName, false,
     "Frames the camera delivered that the graph never took (replaced by a newer one), so far"},
};

std::int64_t monotonic_ns() {
  timespec now{};
  ::clock_gettime(CLOCK_MONOTONIC, &now);
  return now.tv_sec * 1'000'000'000LL + now.tv_nsec;
}

class CameraV4l2 final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    settings_.device = p.get_string("device");
    settings_.width_px = static_cast<int>(p.get_int("width_px"));
    settings_.height_px = static_cast<int>(p.get_int("height_px"));
    settings_.fps = p.get_double("fps");
    settings_.pixel_format = p.get_string("pixel_format");
    settings_.exposure_s = p.get_double("exposure_s");
    settings_.gain = p.get_double("gain");
    camera_id_ = static_cast<std::uint32_t>(p.get_int("camera_id"));
    try {
      calibration_ = omniflow::drivers::load_camera_calibration(p.get_path("calibration"));
      undistorter_.emplace(calibration_);
    } catch (const std::exception& e) {
      return omniflow::Status::error(e.what());
    }
    if (calibration_.width_px != settings_.width_px ||
        calibration_.height_px != settings_.height_px) {
      return omniflow::Status::error(
          fmt::format("the calibration {} is for {}x{} images, but the capture size is {}x{}",
                      p.get_path("calibration"), calibration_.width_px, calibration_.height_px,
                      settings_.width_px, settings_.height_px));
    }
    image_out_ = context.output<omniflow::Image>("image");
    dropped_out_ = context.output<omniflow::Scalar>("dropped");
    return omniflow::Status::ok();
  }

  omniflow::Status start() override {
    try {
      auto grab = omniflow::drivers::open_v4l2_camera(settings_);
      omniflow::drivers::CapturedFrame initial;
      initial.grey = cv::Mat(settings_.height_px, settings_.width_px, CV_8UC1, cv::Scalar(0));
      capture_ = std::make_unique<omniflow::drivers::CaptureThread>(initial, std::move(grab));
    } catch (const std::exception& e) {
      return omniflow::Status::error(e.what());
    }
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    // The graph's clock against CLOCK_MONOTONIC: the smallest (now - release time) seen is the
    // offset with the least scheduling latency in it.
    clock_offset_ns_ = std::min(clock_offset_ns_, monotonic_ns() - context.time_ns);
    if (capture_->failed()) {
      return omniflow::Status::error(
          fmt::format("{}: the camera stopped delivering frames (unplugged?)", settings_.device));
    }
    omniflow::drivers::CapturedFrame* frame = capture_->take();
    if (frame == nullptr) return omniflow::Status::ok();
    omniflow::Image& image = image_out_.write();
    image.header = {std::min(context.time_ns, frame->capture_monotonic_ns - clock_offset_ns_),
                    static_cast<std::uint32_t>(frame->index), omniflow::Frame::kCamera};
    image.camera_id = camera_id_;
    image.width_px = static_cast<std::uint32_t>(settings_.width_px);
    image.height_px = static_cast<std::uint32_t>(settings_.height_px);
    image.stride_bytes = image.width_px;
    image.format = omniflow::PixelFormat::kMono8;
    image.intrinsics = calibration_.undistorted_intrinsics();
    image.data.resize(static_cast<std::size_t>(settings_.width_px) * settings_.height_px);
    cv::Mat target(settings_.height_px, settings_.width_px, CV_8UC1, image.data.data());
    undistorter_->apply(frame->grey, target);
    if (dropped_out_ && capture_->dropped() != last_dropped_) {
      last_dropped_ = capture_->dropped();
      dropped_out_.write() = {{context.time_ns, static_cast<std::uint32_t>(last_dropped_),
                               omniflow::Frame::kUnspecified},
                              static_cast<double>(last_dropped_)};
    }
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    if (!capture_) return omniflow::Status::ok();
    capture_->stop();
    fmt::print("camera_v4l2: {}: {} frames captured, {} dropped (the graph took a newer one)\n",
               settings_.device, capture_->captured(), capture_->dropped());
    capture_.reset();
    return omniflow::Status::ok();
  }

 private:
  omniflow::drivers::V4l2Settings settings_;
  omniflow::drivers::CameraCalibration calibration_;
  std::optional<omniflow::drivers::Undistorter> undistorter_;
  std::unique_ptr<omniflow::drivers::CaptureThread> capture_;
  std::int64_t clock_offset_ns_ = std::numeric_limits<std::int64_t>::max();
  std::uint64_t last_dropped_ = 0;
  std::uint32_t camera_id_ = 0;
  omniflow::Output<omniflow::Image> image_out_;
  omniflow::Output<omniflow::Scalar> dropped_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(CameraV4l2, "camera_v4l2", "1.0.0",
                "Real camera through V4L2: capture thread, newest frame, undistorted", kParams,
                kPorts)
