// A real camera through OpenCV's VideoCapture with the V4L2 backend. Capture runs on its own
// thread and hands the newest frame over through LatestValue, so the graph's tick never waits
// for the device.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include <opencv2/core.hpp>

#include "omniflow/drivers/latest_value.hpp"

namespace omniflow::drivers {

/// One captured frame: 8-bit grey, with the driver's capture time (CLOCK_MONOTONIC, ns). Copies
/// are deep (a cv::Mat copy would share pixels), so the hand-off's three slots never alias.
struct CapturedFrame {
  cv::Mat grey;
  std::int64_t capture_monotonic_ns = 0;
  std::uint64_t index = 0;  ///< Frames the device delivered so far, this one included.

  CapturedFrame() = default;
  CapturedFrame(const CapturedFrame& other)
      : grey(other.grey.clone()),
        capture_monotonic_ns(other.capture_monotonic_ns),
        index(other.index) {}
  CapturedFrame& operator=(const CapturedFrame& other) {
    other.grey.copyTo(grey);
    capture_monotonic_ns = other.capture_monotonic_ns;
    index = other.index;
    return *this;
  }
};

struct V4l2Settings {
  std::string device = "/dev/video0";
  int width_px = 640;
  int height_px = 480;
  double fps = 60.0;
  std::string pixel_format = "GREY";  ///< A V4L2 FourCC: GREY, YUYV, MJPG...
  double exposure_s = 0.0;            ///< 0: automatic exposure.
  double gain = -1.0;                 ///< Negative: automatic gain.
};

/// Checks that `device` is a V4L2 video capture device that can be opened now, so that each
/// failure gets its own cause (VideoCapture reports them all as "cannot open"). Returns an empty
/// string when it is, or the error: no such device, not a device, permission denied, busy, not a
/// V4L2 capture device, pixel format refused.
std::string probe_v4l2_device(const std::string& device, const std::string& pixel_format);

/// Runs `grab` in a loop on its own thread until stopped or until it returns false, publishing
/// each frame it fills. The grab function owns the device; this class owns the thread.
class CaptureThread final {
 public:
  using Grab = std::function<bool(CapturedFrame&)>;
  CaptureThread(const CapturedFrame& initial, Grab grab);
  ~CaptureThread();
  CaptureThread(const CaptureThread&) = delete;
  CaptureThread& operator=(const CaptureThread&) = delete;

  /// The newest frame since the last call, or nullptr. Wait-free.
  CapturedFrame* take() { return frames_.take(); }
  std::uint64_t captured() const { return frames_.published(); }
  /// Frames replaced by a newer one before the graph took them.
  std::uint64_t dropped() const { return frames_.dropped(); }
  /// True once grab() has returned false (the device went away).
  bool failed() const { return failed_.load(std::memory_order_acquire); }
  void stop();

 private:
  LatestValue<CapturedFrame> frames_;
  Grab grab_;
  std::atomic<bool> running_{true};
  std::atomic<bool> failed_{false};
  std::thread thread_;
};

/// Opens the device with the settings (after probe_v4l2_device), checks that the camera gives
/// the mode asked for, and returns the grab function for CaptureThread. Throws
/// std::runtime_error with the cause.
CaptureThread::Grab open_v4l2_camera(const V4l2Settings& settings);

}  // namespace omniflow::drivers
